# The interpretability pass after training (variants with attention): see ablate/interpret/.
# The preset is the dataclass's defaults (ablate/interpret/config.py InterpretConfig, which documents every key): this file names it and
# states only what differs, here nothing. One source of defaults: tests/test_config.py checks load([]) == AppConfig().
