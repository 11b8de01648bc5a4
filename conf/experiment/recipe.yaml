# @package _global_
# The recipe's own ablation: levers of conf/recipe/ on A and F, two seeds, at a budget two cores afford in about
# 40 minutes (`ablate-train experiment=recipe`, then `ablate-report --recipe docs/recipe.md`). Add a lever to the
# sweep with `recipe=default,<lever>,...`; every file in conf/recipe/ is one.
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
  - override /hydra/launcher: local
data:
  val: {n: 100}
  test: {n: 300}
trainer:
  steps: 120
  eval_every: 120
  threads: 1
interpret:
  enabled: false   # the table needs the test metrics only
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      recipe: default,ego_speed_none,l1_metres_off,rnn_kernel_3
      variant: F,A
      seed: 0,1
