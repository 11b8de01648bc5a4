# @package _global_
# A-F x 1 seed, tiny data and model, two cores: `ablate-train experiment=smoke`
defaults:
  - override /data: smoke
  - override /trainer: smoke
  - override /model/feature_net: debug
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: A,B,C,D,E,F
      seed: 0
interpret:  # a lighter interpretability pass: the panel stays complete
  counterfactuals: 16
  episodes: 1
