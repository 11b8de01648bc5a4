"""Dataset caches (uint8 memory maps + manifest) and a torch Dataset over them."""

from ablate.data.cache import DATA_VERSION, SPLITS, DataConfig, SplitConfig, build, build_all, cache_key, check

__all__ = ["DATA_VERSION", "SPLITS", "DataConfig", "SplitConfig", "build", "build_all", "cache_key", "check"]
