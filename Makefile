# `make smoke` and `make test` work on a fresh machine: each creates the environment first if needed (`make smoke`
# only what the smoke sweep needs; `make test` adds the dev extras: ruff, mypy, Ray, Playwright, ...).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEV    := $(VENV)/.installed-dev

.PHONY: env dev system-deps services smoke ui server lint test test-fast bench bench-launchers image base-image lock clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $(STAMP)

$(DEV): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(DEV)

env: $(STAMP)

dev: $(DEV)

# The main job: the smoke sweep of A-F on the embedded MLflow store under runs/; it ends with its table, its page's
# path and the `make ui` address.
smoke: env
	$(BIN)/ablate-train experiment=smoke

# The MLflow UI over that store, on 127.0.0.1 only.
ui: env
	BIN=$(BIN) bash scripts/ui.sh

# The MLflow tracking server on PostgreSQL (scripts/mlflow-server.sh; ABLATE_DB_URI etc. configure it).
server: env
	BIN=$(BIN) bash scripts/mlflow-server.sh

# The CPU image (docker/Dockerfile): docker where a Docker engine answers, else buildah. BASE=<image> builds on
# another base: `make base-image` makes one from Debian's packages for a machine that reaches no registry.
image:
	BASE="$(BASE)" bash scripts/image.sh ablate:cpu

base-image:
	bash scripts/base-image.sh

# docker/constraints.txt: the image's packages pinned, resolved from pyproject.toml
lock: dev
	PY=$(BIN)/python bash scripts/lock.sh

# What the tests drive for real: Chromium, PostgreSQL, SLURM (Debian packages, installed when missing),
# then PostgreSQL and a single-node SLURM cluster started (as root).
system-deps:
	bash scripts/system-deps.sh

services: system-deps
	bash scripts/services.sh

# static checks first: lint (ruff), types (mypy, on all of ablate/) and no import cycle
lint: dev
	$(BIN)/ruff check ablate tests benchmarks scripts
	$(BIN)/mypy
	$(BIN)/python scripts/import_cycles.py

# Every core: one worker runs the tests that drive the engines, in order, the others the rest, a file at a time
# (tests/conftest.py).
test: lint services
	$(BIN)/python -m pytest -q -n auto --dist loadgroup --durations=15 -m "slow or not slow"

# The fast tier: no services, no slow tests (under two minutes on two cores).
test-fast: lint
	$(BIN)/python -m pytest -q

bench: dev
	$(BIN)/python benchmarks/world_data.py
	$(BIN)/python benchmarks/models.py
	$(BIN)/python benchmarks/settings.py --setting memory
	$(BIN)/python benchmarks/settings.py --setting fill
	$(BIN)/python benchmarks/interpret.py
	$(BIN)/python benchmarks/channels_last.py

# Launchers and the tracking server need the engines: run as root, like `make test`.
bench-launchers: dev services
	$(BIN)/python benchmarks/launchers.py

clean:
	rm -rf runs/cache runs/preview runs/sweeps runs/hydra runs/reports
