# @package _global_
# The recipe's own ablation: levers of conf/recipe/ x two seeds at a budget two cores afford. Every lever on A:
#   ablate-train experiment=recipe
# the costlier F on the levers that matter most:
#   ablate-train experiment=recipe variant=F recipe=default,ego_speed_none
# then `ablate-report --recipe docs/recipe.md --parent <A sweep> --parent <F sweep>`. Any file in conf/recipe/ is a
# lever: `recipe=default,<lever>,...`.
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
      variant: A
      seed: 0,1
