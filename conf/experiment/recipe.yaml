# @package _global_
# The recipe's own ablation: every lever of conf/recipe/ on A and F x two seeds, each trained as experiment=ablation
# trains (3,000 steps on the CPU default, two rounds of recovery data), so that a lever is chosen at the budget it is
# used at:
#   ablate-train experiment=recipe
# then `ablate-report --recipe docs/recipe.md --bundle docs/results/recipe --parent <sweep>` (the bundle keeps the runs).
# Any file in conf/recipe/ but average_last and dagger (on here already) is a lever; a subset:
# `recipe=default,<lever>,...`, one variant: `variant=A`.
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
  - override /hydra/launcher: local
trainer:
  steps: 3000
  eval_every: 1000   # validation, open and closed loop, at steps 1,000 and 2,000 too: how a lever's runs got there
  threads: 1
  average_last: 200   # as experiment=ablation
data:
  val: {n: 100}   # the split the levers are chosen on
  test: {n: 300}
  recovery: {rounds: 2}   # as experiment=ablation
interpret:
  enabled: false   # the table reads the validation metrics only (the defaults are chosen there)
closed_loop:
  val_scenes: 40   # the validation scenes driven: the table's closed-loop columns (the test scenes stay undriven)
  val_every_eval: true
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: F,A   # the costlier first, so that no core idles at the end
      recipe: glob(*,exclude=[average_last,dagger])   # on here already (the variance study keeps average_last's file)
      seed: 0,1
