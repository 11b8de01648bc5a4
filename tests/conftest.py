"""Fixtures shared by every test module; `tests/` is on the path, so `helpers` imports as a package."""

import pytest

from ablate.raster import RasterConfig
from ablate.world import WorldConfig


@pytest.fixture
def world() -> WorldConfig:
    return WorldConfig()


@pytest.fixture
def raster() -> RasterConfig:
    return RasterConfig()
