#!/usr/bin/env bash
# The MLflow tracking server on PostgreSQL, bound to 127.0.0.1 unless ABLATE_SERVER_HOST says otherwise.
#   ABLATE_DB_URI      postgresql+psycopg2://ablate:ablate@127.0.0.1:5432/ablate   (the driver must be named:
#                      a bare postgresql:// makes SQLAlchemy 2.1 look for psycopg 3, and the server dies)
#   ABLATE_ARTIFACTS   a folder (default runs/server-artifacts) or a bucket path (s3://..., gs://...)
#   ABLATE_SERVER_HOST 127.0.0.1      ABLATE_SERVER_PORT 5000      ABLATE_SERVER_WORKERS 2
# --auth (first argument): MLflow's basic-auth app (users, passwords, per-experiment permissions; it needs
# mlflow[auth], which ablate depends on). Its settings:
#   ABLATE_ADMIN_PASSWORD      the admin's password (required; the admin is ABLATE_ADMIN_USER, default admin)
#   ABLATE_AUTH_DB_URI         where users and permissions live (default sqlite:///<repo>/runs/server-auth.db)
#   ABLATE_DEFAULT_PERMISSION  what a new user may do in every experiment: READ (default), EDIT, MANAGE,
#                              NO_PERMISSIONS
#   MLFLOW_FLASK_SERVER_SECRET_KEY  the session secret; default: generated once into runs/server-secret (mode 600)
# Clients name their user in MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD.
# Extra arguments go to `mlflow server`.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${BIN:-.venv/bin}"
AUTH=()
if [ "${1:-}" = "--auth" ]; then
  shift
  if [ -z "${ABLATE_ADMIN_PASSWORD:-}" ]; then
    echo "mlflow-server: --auth needs ABLATE_ADMIN_PASSWORD (the admin's password); set it and start again" >&2
    exit 2
  fi
  mkdir -p runs
  if [ -z "${MLFLOW_FLASK_SERVER_SECRET_KEY:-}" ]; then
    if [ ! -s runs/server-secret ]; then
      (umask 077; "$BIN/python" -c 'import secrets; print(secrets.token_hex(32))' > runs/server-secret)
    fi
    MLFLOW_FLASK_SERVER_SECRET_KEY="$(cat runs/server-secret)"
  fi
  export MLFLOW_FLASK_SERVER_SECRET_KEY
  INI="${ABLATE_AUTH_INI:-$PWD/runs/server-auth.ini}"
  umask 077
  printf '[mlflow]\ndefault_permission = %s\ndatabase_uri = %s\nadmin_username = %s\nadmin_password = %s\nauthorization_function = mlflow.server.auth:authenticate_request_basic_auth\n' \
    "${ABLATE_DEFAULT_PERMISSION:-READ}" "${ABLATE_AUTH_DB_URI:-sqlite:///$PWD/runs/server-auth.db}" \
    "${ABLATE_ADMIN_USER:-admin}" "$ABLATE_ADMIN_PASSWORD" > "$INI"
  umask 022
  export MLFLOW_AUTH_CONFIG_PATH="$INI"
  AUTH=(--app-name basic-auth)
fi
DB="${ABLATE_DB_URI:-postgresql+psycopg2://ablate:ablate@127.0.0.1:5432/ablate}"
case "$DB" in
  postgresql://*) echo "mlflow-server: write the driver into the URI: postgresql+psycopg2://${DB#postgresql://}" >&2; exit 2 ;;
esac
ART="${ABLATE_ARTIFACTS:-$PWD/runs/server-artifacts}"
case "$ART" in *://*) ;; *) mkdir -p "$ART"; ART="$(cd "$ART" && pwd)" ;; esac
exec "$BIN/mlflow" server --backend-store-uri "$DB" --artifacts-destination "$ART" --serve-artifacts \
  --host "${ABLATE_SERVER_HOST:-127.0.0.1}" --port "${ABLATE_SERVER_PORT:-5000}" --workers "${ABLATE_SERVER_WORKERS:-2}" \
  "${AUTH[@]}" "$@"
