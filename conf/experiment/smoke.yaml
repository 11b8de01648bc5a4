# @package _global_
# A-F x 1 seed, tiny data and model, two cores: `ablate-train experiment=smoke`
defaults:
  - override /data: smoke
  - override /raster: smoke   # 64 px: the smoke sweep proves the path, it does not need the CPU default's detail
  - override /trainer: smoke
  - override /model/feature_net: debug
  - override /hydra/launcher: local   # trainer=smoke runs one thread per job: two jobs at once on two cores
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: F,E,D,C,B,A   # the slowest first: no core idles at the end
      seed: 0
data:
  recovery: {rounds: 1, scenes: 2, horizon_s: 2.0}   # the ablation's recovery data, one small round
interpret:  # a lighter interpretability pass: the panel stays complete
  counterfactuals: 16
  episodes: 1
  deletions: 8
closed_loop:  # every variant drives a few test scenes: the machinery runs, the figures are not the point
  enabled: true
  val_scenes: 4   # and a few validation scenes (val.closed_loop.*)
  scenes: 8
  horizon_s: 4.0
  counterfactuals: 2
