#!/usr/bin/env bash
# The MLflow tracking server on PostgreSQL, bound to 127.0.0.1 unless ABLATE_SERVER_HOST says otherwise.
#   ABLATE_DB_URI      postgresql+psycopg2://ablate:ablate@127.0.0.1:5432/ablate   (the driver must be named:
#                      a bare postgresql:// makes SQLAlchemy 2.1 look for psycopg 3, and the server dies)
#   ABLATE_ARTIFACTS   a folder (default runs/server-artifacts) or a bucket path (s3://..., gs://...)
#   ABLATE_SERVER_HOST 127.0.0.1      ABLATE_SERVER_PORT 5000      ABLATE_SERVER_WORKERS 2
# Extra arguments go to `mlflow server` (e.g. --app-name basic-auth; see README, "Tracking for teams").
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${BIN:-.venv/bin}"
DB="${ABLATE_DB_URI:-postgresql+psycopg2://ablate:ablate@127.0.0.1:5432/ablate}"
case "$DB" in
  postgresql://*) echo "mlflow-server: write the driver into the URI: postgresql+psycopg2://${DB#postgresql://}" >&2; exit 2 ;;
esac
ART="${ABLATE_ARTIFACTS:-$PWD/runs/server-artifacts}"
case "$ART" in *://*) ;; *) mkdir -p "$ART"; ART="$(cd "$ART" && pwd)" ;; esac
exec "$BIN/mlflow" server --backend-store-uri "$DB" --artifacts-destination "$ART" --serve-artifacts \
  --host "${ABLATE_SERVER_HOST:-127.0.0.1}" --port "${ABLATE_SERVER_PORT:-5000}" --workers "${ABLATE_SERVER_WORKERS:-2}" "$@"
