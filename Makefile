# `make smoke` and `make test` work on a fresh machine: each creates the environment first if needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: env smoke test bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

env: $(STAMP)

# The main job: build the smoke dataset (train/val/test caches under runs/cache) and write its preview.
smoke: env
	$(BIN)/ablate-data build data=smoke
	$(BIN)/ablate-data show data=smoke --n 6 --out runs/preview/smoke.png

test: env
	$(BIN)/python -m pytest -q

bench: env
	$(BIN)/python benchmarks/world_data.py
	$(BIN)/python benchmarks/models.py

clean:
	rm -rf runs/cache runs/preview
