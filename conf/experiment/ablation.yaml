# @package _global_
# A-F x 3 seeds at the CPU default, packed onto the cores (hydra/launcher=local: cores // trainer.threads jobs
# at once), the longest variants first so that no core idles at the end: `ablate-train experiment=ablation`.
# 1,000 steps of 16 samples in the channels_last layout (trainer=cpu), on the stride-8 CPU model (docs/shapes.md:
# about 1.9x the samples/s of stride 4, which afforded 600 steps in 88.9 min). All 18 jobs, data build,
# interpretability and closed loop included, took 71.3 min on two cores at f459d57 (docs/findings.md).
defaults:
  - override /data: default
  - override /trainer: cpu
  - override /model/feature_net: cpu
  - override /hydra/launcher: local
trainer:
  steps: 1000
  eval_every: 1000
  threads: 1
  average_last: 200   # evaluate, drive and keep the mean of the last 200 steps' weights: a third of B − A's per-seed SD (docs/variance.md)
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      variant: F,E,D,C,B,A
      seed: 0,1,2
closed_loop:  # every run drives 40 test scenes for 8 s after training, 10 of them again without their cause
  enabled: true
  val_scenes: 20   # and 20 validation scenes (val.closed_loop.*)
  suites: [nudge, recover, slow_car, stop_sign, red_light]   # and ChauffeurNet's stress tests, 10 scenes each
  suite_scenes: 10
  scenes: 40
  counterfactuals: 10
