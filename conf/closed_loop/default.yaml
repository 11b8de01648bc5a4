# Closed-loop evaluation (ablate/drive/): each trained run drives the first `scenes` test scenes for
# `horizon_s`, with the expert, constant velocity and IDM driven beside it as references (`references`; `tracked`,
# the expert's plans through the tracker, on demand). `ablate-drive` runs it
# on its own. Off by default; experiment=ablation and experiment=smoke turn it on.
# The preset is the dataclass's defaults (ablate/drive/config.py ClosedLoopConfig, which documents every key): this file names it and
# states only what differs, here nothing. One source of defaults: tests/test_config.py checks load([]) == AppConfig().
