# ablate on the CPU: the same commands as outside the image (`make smoke`, `make test` minus its system setup).
# Build from the repository root: `make image` (docker where a Docker engine answers, else buildah), or
#   docker build -f docker/Dockerfile -t ablate:cpu .
# BASE: any Debian-like image with Python 3.11 and apt; scripts/base-image.sh makes one from Debian's packages for
# a machine that reaches no registry. TORCH_INDEX: where torch's CPU wheel comes from (empty: pip's own config).
ARG BASE=python:3.11.11-slim-bookworm
FROM ${BASE} AS base

RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends make git curl ca-certificates \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 ablate
WORKDIR /home/ablate/ablate
USER ablate

# the dependencies first (their layer survives a change of the code): the versions of docker/constraints.txt
# (`make lock` writes it), torch 2.13.0's CPU wheel among them
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
COPY --chown=ablate:ablate docker/constraints.txt ./docker-deps/
RUN python3 -m venv .venv \
 && .venv/bin/pip install --no-cache-dir --quiet ${TORCH_INDEX:+--extra-index-url ${TORCH_INDEX}} \
      -c docker-deps/constraints.txt -r docker-deps/constraints.txt

COPY --chown=ablate:ablate . .
RUN .venv/bin/pip install --no-cache-dir --quiet --no-deps -e . && touch .venv/.installed \
 && mkdir -p runs && rm -rf docker-deps

ENV PATH=/home/ablate/ablate/.venv/bin:$PATH
VOLUME /home/ablate/ablate/runs
HEALTHCHECK --interval=30s --timeout=10s --retries=3 CMD ["python", "-c", "import ablate, torch, mlflow"]
CMD ["make", "smoke"]
