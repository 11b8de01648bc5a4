#!/usr/bin/env bash
# `make ui`: the MLflow UI over runs/mlflow.db on 127.0.0.1:5000, and the address of its runs view (a fresh
# browser otherwise opens MLflow's GenAI start page, not the runs table).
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
echo "ui: the runs of experiment 'ablate': http://127.0.0.1:$PORT/#/experiments/$EXP/runs"
exec "$BIN/mlflow" ui --backend-store-uri "sqlite:///$DB" --host 127.0.0.1 --port "$PORT"
