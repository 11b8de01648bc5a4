# 96^2 -> 12 x 12 x 32 on two cores: stride 8 (the paper's), cells of 4 m. At equal wall time it trained A at 1.9x
# the samples/s of stride 4 (24 x 24 cells of 2 m) to a validation ADE / CV of 0.39 against 0.52 (docs/shapes.md)
# The preset is the dataclass's defaults (ablate/models/config.py FeatureNetConfig, which documents every key): this file names it and
# states only what differs, here nothing. One source of defaults: tests/test_config.py checks load([]) == AppConfig().
