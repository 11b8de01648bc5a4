"""Fixtures shared by every test module; `tests/` is on the path, so `helpers` imports as a package."""

from pathlib import Path

import pytest
import torch

from ablate.raster import RasterConfig
from ablate.world import WorldConfig

# The suite's models are tiny: one intra-op thread each. Two threads on two busy cores (a sweep beside the tests)
# made one debug-size forward and backward of F take 11 s instead of 0.13 s, OpenMP spinning for its peer.
# A fit sets its own (trainer.threads).
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _mlflow_http_limits():
    """`tracking.open_store` bounds MLflow's HTTP calls through the process's environment (set once: a process has
    one tracking config). A test that opens a store in this process must not hand its limits to the ablate-train
    processes later tests start (a 2-s timeout from a test of an unreachable server failed a loaded live one)."""
    import os

    before = {k: v for k, v in os.environ.items() if k.startswith("MLFLOW_HTTP_REQUEST_")}
    yield
    for k in [k for k in os.environ if k.startswith("MLFLOW_HTTP_REQUEST_")]:
        del os.environ[k]
    os.environ.update(before)


@pytest.fixture
def world() -> WorldConfig:
    return WorldConfig()


@pytest.fixture
def raster() -> RasterConfig:
    return RasterConfig()


# Folders a library drops in the folder it runs from (MLflow's ./mlruns) when a store is opened carelessly: the
# suite fails if one appears in the checkout or in the folder pytest started from.
STRAYS = ("mlruns",)
PLACES = {Path(__file__).resolve().parents[1], Path.cwd()}


def _strays() -> set[Path]:
    return {place / name for place in PLACES for name in STRAYS if (place / name).exists()}


IMAGE_TESTS = "tests/docker/test_image.py"
SERVICES = "services"  # the xdist group of every file with a test that drives an engine: one worker, in order
_IMAGES = pytest.StashKey[bool]()


@pytest.hookimpl(trylast=True)  # after `-m` has deselected: a tier without the image tests starts no build
def pytest_collection_modifyitems(session, config, items) -> None:
    """Every file is one xdist group (`--dist loadgroup`: its module fixtures built once), except that every file
    with a services test joins one group, which one worker runs in order while the others take the rest: the
    engines (one PostgreSQL, one SLURM) see one test at a time. That group runs first and the image tests last in
    it: their builds (helpers.images), started by its first test, overlap the rest of the suite."""
    services = {i.path for i in items if i.get_closest_marker("services")}
    for i in items:
        i.add_marker(pytest.mark.xdist_group(SERVICES if i.path in services else i.nodeid.split("::")[0]))
    images = [i for i in items if i.nodeid.startswith(IMAGE_TESTS)]
    engines = [i for i in items if i.path in services and i not in images]
    items[:] = engines + images + [i for i in items if i.path not in services]
    config.stash[_IMAGES] = any("missing" not in i.name for i in images)


def pytest_runtest_setup(item) -> None:
    if item.config.stash.get(_IMAGES, False) and any(m.args == (SERVICES,) for m in item.iter_markers("xdist_group")):
        from helpers import images

        images.start()  # where the services group runs: the image builds begin with it


def pytest_sessionstart(session) -> None:
    session.config.stash[_BEFORE] = _strays()


def pytest_sessionfinish(session, exitstatus) -> None:
    from helpers import images

    images.stop()
    new = _strays() - session.config.stash.get(_BEFORE, set())
    if new:
        session.config.get_terminal_writer().line(
            f"the tests left {', '.join(map(str, sorted(new)))}: a store was opened without ablate.tracking's "
            "artifact root; open it with open_store", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


_BEFORE = pytest.StashKey[set]()
