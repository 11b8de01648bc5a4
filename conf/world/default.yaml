# The procedural world (ablate/world/config.py documents every key; units: m, s, rad).
# The preset is the dataclass's defaults (ablate/world/config.py WorldConfig, which documents every key): this file names it and
# states only what differs, here nothing. One source of defaults: tests/test_config.py checks load([]) == AppConfig().
