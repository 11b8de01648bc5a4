# Small enough for two CPU cores: 96 px at 0.5 m/px = 48 m, 38.4 m ahead; a car is ~9 x 4 px.
# The preset is the dataclass's defaults (ablate/raster/channels.py RasterConfig, which documents every key): this file names it and
# states only what differs, here nothing. One source of defaults: tests/test_config.py checks load([]) == AppConfig().
