# A few hundred samples: enough to look at and to train a smoke run on two cores.
# The preset is the dataclass's defaults (ablate/data/cache.py DataConfig, which documents every key): this file names it and
# states only what differs, here nothing. One source of defaults: tests/test_config.py checks load([]) == AppConfig().
