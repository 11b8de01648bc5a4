# @package _global_
# The recipe's own ablation: every lever of conf/recipe/ on A and F x two seeds, each trained as experiment=ablation
# trains (1,000 steps on the CPU default), so that a lever is chosen at the budget it is used at:
#   ablate-train experiment=recipe
# then `ablate-report --recipe docs/recipe.md --bundle docs/results/recipe --parent <sweep>` (the bundle keeps the runs).
# Any file in conf/recipe/ but average_last is a lever; a subset: `recipe=default,<lever>,...`, one variant: `variant=A`.
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
  - override /hydra/launcher: local
data:
  val: {n: 100}   # the split the levers are chosen on
  test: {n: 300}
trainer:
  steps: 1000
  eval_every: 1000
  threads: 1
  average_last: 200   # as experiment=ablation
interpret:
  enabled: false   # the table reads the validation metrics only (the defaults are chosen there)
closed_loop:
  val_scenes: 40   # the validation scenes driven: the table's closed-loop columns (the test scenes stay undriven)
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: F,A   # the costlier first, so that no core idles at the end
      recipe: glob(*,exclude=average_last)   # average_last: on here already (the variance study keeps its file)
      seed: 0,1
