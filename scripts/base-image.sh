#!/usr/bin/env bash
# A base image for docker/Dockerfile made from Debian's packages, for a machine that reaches Debian's mirror but no
# container registry: Debian bookworm (its python3 is 3.11) with python3-venv, make, git, curl and useradd, built by
# mmdebstrap and imported into buildah's store (or docker's, where a Docker engine answers).
#   bash scripts/base-image.sh [TAG]          (default localhost/ablate-base:bookworm; needs root)
#   make image BASE=localhost/ablate-base:bookworm
set -euo pipefail
TAG=${1:-localhost/ablate-base:bookworm}
SUITE=${SUITE:-bookworm}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
command -v mmdebstrap >/dev/null 2>&1 || { echo "base-image: mmdebstrap is missing: apt-get install mmdebstrap" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
t0=$(date +%s)
mmdebstrap --quiet --variant=minbase --include=python3,python3-venv,make,git,curl,ca-certificates,passwd \
  --aptopt='APT::Install-Recommends "false"' "$SUITE" "$tmp/rootfs.tar" "$MIRROR"
if command -v docker >/dev/null 2>&1 && docker info >/dev/null 2>&1; then
  docker import --change 'CMD ["/bin/bash"]' --change 'ENV LANG=C.UTF-8' "$tmp/rootfs.tar" "$TAG" >/dev/null
elif command -v buildah >/dev/null 2>&1; then
  ctr=$(buildah from scratch)
  buildah add --quiet "$ctr" "$tmp/rootfs.tar" / >/dev/null
  buildah config --cmd /bin/bash --env LANG=C.UTF-8 "$ctr"
  buildah commit --quiet --rm "$ctr" "$TAG" >/dev/null
else
  echo "base-image: neither docker (with a running engine) nor buildah found: apt-get install buildah, or install Docker" >&2
  exit 1
fi
echo "base-image: $TAG ($SUITE, $(du -h "$tmp/rootfs.tar" | cut -f1) rootfs) in $(( $(date +%s) - t0 )) s"
