# @package _global_
# The recipe's own ablation: every lever of conf/recipe/ on A and F, two seeds, at a budget two cores afford
# (`ablate-train experiment=recipe`, then `ablate-report --recipe docs/recipe.md`).
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
  - override /hydra/launcher: local
trainer:
  steps: 250
  eval_every: 250
  threads: 1
interpret:
  enabled: false   # the table needs the test metrics only
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      recipe: default,ego_speed_none,ego_speed_plane,rnn_kernel_3,robustness,gaussian_targets,l1_metres_off,warmup,attention_group_norm
      variant: A,F
      seed: 0,1
