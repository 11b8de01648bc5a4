# The preset is the dataclass's defaults (ablate/tracking.py TrackingConfig, which documents every key): this file names it and
# states only what differs, here nothing. One source of defaults: tests/test_config.py checks load([]) == AppConfig().
