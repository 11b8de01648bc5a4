import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "world"))  # invariants.py, shared by the world tests

from ablate.raster import RasterConfig  # noqa: E402
from ablate.world import WorldConfig  # noqa: E402


@pytest.fixture
def world() -> WorldConfig:
    return WorldConfig()


@pytest.fixture
def raster() -> RasterConfig:
    return RasterConfig()
