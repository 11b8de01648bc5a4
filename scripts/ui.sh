#!/usr/bin/env bash
# `make ui`: the MLflow UI over runs/mlflow.db on 127.0.0.1:5000, and the address of its runs view (a fresh
# browser otherwise opens MLflow's GenAI start page, not the runs table), printed once the server answers.
set -euo pipefail
BIN=${BIN:-.venv/bin}
DB="$(pwd)/runs/mlflow.db"
PORT=${ABLATE_UI_PORT:-5000}
if [[ ! -f "$DB" ]]; then
  echo "ui: no store at $DB yet; run \`make smoke\` (or any ablate-train) first" >&2
  exit 2
fi
EXP=$("$BIN/python" - "$DB" <<'PY'
import sqlite3, sys
row = sqlite3.connect(sys.argv[1]).execute(
    "select experiment_id from experiments where name = 'ablate' and lifecycle_stage = 'active'").fetchone()
print(row[0] if row else 0)
PY
)
"$BIN/mlflow" ui --backend-store-uri "sqlite:///$DB" --host 127.0.0.1 --port "$PORT" &
SERVER=$!
trap 'kill "$SERVER" 2>/dev/null; wait "$SERVER" 2>/dev/null' INT TERM EXIT
echo "ui: starting the MLflow UI on 127.0.0.1:$PORT ..."
for _ in $(seq 1 240); do  # a cold start (database migrations, the UI's imports) takes up to about a minute
  if "$BIN/python" -c "import sys, urllib.request; urllib.request.urlopen('http://127.0.0.1:$PORT/health', timeout=2)" 2>/dev/null; then
    echo "ui: the runs of experiment 'ablate': http://127.0.0.1:$PORT/#/experiments/$EXP/runs (Ctrl-C stops it)"
    wait "$SERVER"
    exit $?
  fi
  if ! kill -0 "$SERVER" 2>/dev/null; then
    wait "$SERVER"; rc=$?
    echo "ui: the MLflow UI exited ($rc) before it answered; is port $PORT taken? ABLATE_UI_PORT=<port> make ui picks another" >&2
    exit 1
  fi
  sleep 0.5
done
echo "ui: the MLflow UI did not answer on 127.0.0.1:$PORT within 120 s" >&2
exit 1
