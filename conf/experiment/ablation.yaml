# @package _global_
# A-F x 3 seeds at the CPU default: `ablate-train experiment=ablation hydra/launcher=joblib`
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: A,B,C,D,E,F
      seed: 0,1,2
