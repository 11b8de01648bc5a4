# ablate on the CPU: the same commands as outside the image (`make smoke`, `make test` minus its system setup).
# Build from the repository root: docker build -f docker/Dockerfile -t ablate:cpu .
FROM python:3.11.11-slim-bookworm

RUN apt-get update \
 && apt-get install -y --no-install-recommends make git curl \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 ablate
WORKDIR /home/ablate/ablate
COPY --chown=ablate:ablate . .
USER ablate

# torch 2.13.0's CPU wheel, then the project (make env creates .venv and installs it with the dev tools)
RUN python -m venv .venv \
 && .venv/bin/pip install --no-cache-dir --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
 && make env

ENV PATH=/home/ablate/ablate/.venv/bin:$PATH
HEALTHCHECK --interval=30s --timeout=10s --retries=3 CMD ["python", "-c", "import ablate, torch, mlflow"]
CMD ["make", "smoke"]
