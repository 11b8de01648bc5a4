"""Each split's cache, from its source (`data.source`): the procedural world's seeds (ablate/data/cache.py) or a
log dataset's shards (ablate/womd/cache.py)."""

from __future__ import annotations

from pathlib import Path

from ablate.data.cache import build, cache_key, split_world
from ablate.data.config import SPLITS, DataConfig
from ablate.raster import RasterConfig
from ablate.womd import cache as womd
from ablate.womd.reader import shards
from ablate.world import WorldConfig


def split_folder(world: WorldConfig, raster: RasterConfig, data: DataConfig, split: str) -> Path:
    """Where `split`'s cache is (built or not)."""
    root = Path(data.root).absolute() / "data"
    if data.source == "womd":
        return root / f"{split}-{womd.cache_key(world, raster, data, split, shards(data.womd.shards_of(split)))}"
    return root / f"{split}-{cache_key(split_world(world, data, split), raster, getattr(data, split))}"


def build_split(world: WorldConfig, raster: RasterConfig, data: DataConfig, split: str, progress: bool = True,
                workers: int | None = None) -> Path:
    """`split`'s cache folder, built if needed: from the world's seeds, or from WOMD's shards (data.source)."""
    w = data.workers if workers is None else workers
    root = Path(data.root) / "data"
    if data.source == "womd":
        return womd.build(world, raster, data, split, root, w, progress)
    return build(split_world(world, data, split), raster, getattr(data, split), root, split, w, progress)


def build_all(world: WorldConfig, raster: RasterConfig, data: DataConfig, splits=SPLITS, progress: bool = True,
              workers: int | None = None) -> dict[str, Path]:
    return {s: build_split(world, raster, data, s, progress, workers) for s in splits}
