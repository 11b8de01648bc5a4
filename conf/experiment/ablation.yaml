# @package _global_
# A-F x 3 seeds at the CPU default, packed onto the cores (hydra/launcher=local: cores // trainer.threads jobs
# at once), the longest variants first so that no core idles at the end: `ablate-train experiment=ablation`.
# 3,000 steps of 16 samples in the channels_last layout (trainer=cpu), on the stride-8 CPU model (docs/shapes.md),
# with two rounds of expert-labelled recovery data (docs/recipe.md: the models drive in closed loop only with both).
# About 4.4 h on two cores from the recipe's job times (docs/findings.md); at 1,000 steps without recovery data the
# sweep took 71.3 min (`trainer.steps=1000 data.recovery.rounds=0`).
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
  - override /hydra/launcher: local
trainer:
  steps: 3000
  eval_every: 3000
  threads: 1
  average_last: 200   # evaluate, drive and keep the mean of the last 200 steps' weights: a third of B − A's per-seed SD (docs/variance.md)
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: F,E,D,C,B,A
      seed: 0,1,2
data:
  recovery:
    rounds: 2   # conf/recipe/dagger.yaml's: at half and three quarters of training, 32 scenes each, a quarter of each batch
closed_loop:  # every run drives 40 test scenes for 8 s after training, 10 of them again without their cause
  enabled: true
  val_scenes: 20   # and 20 validation scenes (val.closed_loop.*)
  suites: [nudge, recover, slow_car, stop_sign, red_light]   # and ChauffeurNet's stress tests, 10 scenes each
  suite_scenes: 10
  scenes: 40
  counterfactuals: 10
