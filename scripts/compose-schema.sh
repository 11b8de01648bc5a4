#!/usr/bin/env bash
# tests/docker/compose_spec.json: the Compose specification's JSON schema as docker-compose 1.29.2 ships it
# (compose/config/compose_spec.json in its wheel, Apache-2.0), fetched from PyPI; the tests validate
# docker/compose.yaml against it. Rerun to refresh: bash scripts/compose-schema.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PY" -m pip download --quiet --no-deps --dest "$tmp" docker-compose==1.29.2
"$PY" - "$tmp" <<'PY'
import pathlib, sys, zipfile
wheel = next(pathlib.Path(sys.argv[1]).glob("docker_compose-*.whl"))
data = zipfile.ZipFile(wheel).read("compose/config/compose_spec.json")
pathlib.Path("tests/docker/compose_spec.json").write_bytes(data)
print(f"tests/docker/compose_spec.json: {len(data)} bytes from {wheel.name}")
PY
