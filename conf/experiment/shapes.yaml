# @package _global_
# Model and batch shapes at equal wall time, for accuracy per second: every shape of conf/shape/ trains variant A
# for the same 270 s of training steps (what A trained for in the 600-step ablation at stride 4), two seeds, one-thread jobs two
# at a time as in the ablation:
#   ablate-train experiment=shapes
# then `ablate-report --shapes docs/shapes.md --parent <sweep>`. A subset: `shape=default,<shape>,...`.
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
  - override /hydra/launcher: local
data:
  test: {n: 300}   # the table reads the validation split (a default is chosen there)
trainer:
  steps: 100000    # never reached: the budget ends each run
  budget_s: 270
  eval_every: 100000
  threads: 1
interpret:
  enabled: false
closed_loop:
  val_scenes: 20   # the validation scenes driven: the table's closed-loop columns
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      shape: glob(*)
      variant: A
      seed: 0,1
