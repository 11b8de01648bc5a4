#!/usr/bin/env bash
# Build ablate's CPU image (docker/Dockerfile) with docker where a Docker engine answers, else with buildah
# (--isolation chroot: no daemon, no user namespaces needed).
#   bash scripts/image.sh [TAG]               (default ablate:cpu)
# Environment: BASE (the FROM image; default the Dockerfile's python:3.11.11-slim-bookworm), TORCH_INDEX (where
# torch's CPU wheel comes from; empty: pip's own configuration), TARGET (a build stage), NO_CACHE=1 (rebuild every
# layer), DOCKERFILE (default docker/Dockerfile). Where pip is configured to read local folders (a wheel mirror),
# buildah mounts that configuration and those folders read-only into the build, so that the image installs the same
# files; docker builds take pip's defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
TAG=${1:-ablate:cpu}
DOCKERFILE=${DOCKERFILE:-docker/Dockerfile}
args=(-f "$DOCKERFILE" -t "$TAG")
[ -n "${BASE:-}" ] && args+=(--build-arg "BASE=$BASE")
[ -n "${TORCH_INDEX+x}" ] && args+=(--build-arg "TORCH_INDEX=$TORCH_INDEX")
[ -n "${TARGET:-}" ] && args+=(--target "$TARGET")
[ "${NO_CACHE:-0}" = 1 ] && args+=(--no-cache)
base=${BASE:-$(sed -n 's/^ARG BASE=//p' "$DOCKERFILE" | head -1)}
if command -v docker >/dev/null 2>&1 && docker info >/dev/null 2>&1; then
  if ! docker image inspect "$base" >/dev/null 2>&1 && ! docker pull --quiet "$base" >/dev/null 2>&1; then
    echo "image: base image $base is neither local nor pullable; name another with BASE=, or make one: bash scripts/base-image.sh" >&2
    exit 1
  fi
  exec docker build "${args[@]}" .
fi
if ! command -v buildah >/dev/null 2>&1; then
  echo "image: neither docker (with a running engine) nor buildah found: install Docker, or apt-get install buildah" >&2
  exit 1
fi
if ! buildah inspect --type image "$base" >/dev/null 2>&1 && ! buildah pull --quiet "$base" >/dev/null 2>&1; then
  echo "image: base image $base is neither local nor pullable; name another with BASE=, or make one: bash scripts/base-image.sh" >&2
  exit 1
fi
# pip's configuration as it takes effect here (site, user and environment merged), as the build's /etc/pip.conf,
# and the local folders and files it names (a wheel mirror, a constraints file, the CA bundle), read-only, at the
# same paths: the image then installs the same files this machine does
conf=$(mktemp)
trap 'rm -f "$conf"' EXIT
while read -r spec; do args+=(--volume "$spec"); done < <(python3 - "$conf" <<'PY'
import os, subprocess, sys
lines = subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True).stdout.splitlines()
conf, mounts = {}, {}
for line in lines:
    key, _, value = line.partition("=")
    section, _, name = key.rpartition(".")
    value = value.strip("'\"")
    conf[name] = value  # later lines (the environment) win, as in pip
    for p in value.split():
        p = p.removeprefix("file://")
        if not p.startswith("/") or not os.path.exists(p):
            continue
        if name == "cert" or os.path.isfile(p):
            mounts[p] = p if name == "cert" else os.path.dirname(p)
        else:  # a PEP 503 index's pages link to files beside it
            mounts[p] = os.path.dirname(p.rstrip("/")) if p.rstrip("/").endswith("/simple") else p
with open(sys.argv[1], "w") as f:
    f.write("[global]\n" + "".join(f"{k} = {v}\n" for k, v in conf.items()))
for m in sorted(set(mounts.values())):
    print(f"{m}:{m}:ro")
PY
)
[ -s "$conf" ] && chmod 644 "$conf" && args+=(--volume "$conf:/etc/pip.conf:ro")
buildah build --isolation chroot --layers --format docker "${args[@]}" .  # docker format: it keeps HEALTHCHECK
