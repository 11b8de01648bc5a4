"""Dataset caches (uint8 memory maps + manifest) and a torch Dataset over them. The configuration (data/config.py)
imports alone; the cache builder (and each source's, ablate/data/sources.py) loads when one of its names is first
used."""

from ablate.data.config import SPLITS, DataConfig, SplitConfig

_CACHE = ("DATA_VERSION", "build", "cache_key", "check")
_SOURCES = ("build_all", "build_split", "split_folder")
__all__ = ["SPLITS", "DataConfig", "SplitConfig", *_CACHE, *_SOURCES]


def __getattr__(name: str):
    if name in _CACHE or name in _SOURCES:
        import importlib

        return getattr(importlib.import_module("ablate.data.cache" if name in _CACHE else "ablate.data.sources"), name)
    raise AttributeError(f"module 'ablate.data' has no attribute {name!r}")
