"""Dataset caches (uint8 memory maps + manifest) and a torch Dataset over them. The configuration (data/config.py)
imports alone; the cache builder loads when one of its names is first used."""

from ablate.data.config import SPLITS, DataConfig, SplitConfig

_CACHE = ("DATA_VERSION", "build", "build_all", "cache_key", "check")
__all__ = ["SPLITS", "DataConfig", "SplitConfig", *_CACHE]


def __getattr__(name: str):
    if name in _CACHE:
        import importlib

        return getattr(importlib.import_module("ablate.data.cache"), name)
    raise AttributeError(f"module 'ablate.data' has no attribute {name!r}")
