#!/usr/bin/env bash
# docker/constraints.txt: every package `pip install -e '.[dev]'` resolves to, pinned (name==version), so that the
# same commit gives the same installed set in the image. pip resolves without installing (--dry-run --report);
# the project itself is left out. Rerun after a change of pyproject.toml's dependencies: make lock
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
out=docker/constraints.txt
report=$(mktemp)
log=$(mktemp)
trap 'rm -f "$report" "$log"' EXIT
if ! "$PY" -m pip install --quiet --dry-run --ignore-installed --report "$report" -e '.[dev]' >"$log" 2>&1; then
  tail -20 "$log" >&2
  echo "lock: pip could not resolve '.[dev]' (above); fix pyproject.toml's dependencies or the index" >&2
  exit 1
fi
"$PY" - "$report" "$out" <<'PY'
import json, sys
report, out = sys.argv[1:]
rows = sorted((i["metadata"]["name"].lower(), i["metadata"]["version"]) for i in json.load(open(report))["install"])
rows = [(n, v) for n, v in rows if n != "ablate"]  # the project itself is installed from the context
with open(out, "w") as f:
    f.write("# Written by scripts/lock.sh (make lock) from pyproject.toml: the image's packages, pinned.\n")
    f.writelines(f"{n}=={v}\n" for n, v in rows)
print(f"{out}: {len(rows)} packages")
PY
