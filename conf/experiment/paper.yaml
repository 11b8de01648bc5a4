# @package _global_
# The paper's sizes (400^2, 50 x 50 x 128), for a GPU
defaults:
  - override /data: default
  - override /raster: paper
  - override /trainer: gpu
  - override /model/feature_net: paper
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: A,B,C,D,E,F
      seed: 0,1,2
