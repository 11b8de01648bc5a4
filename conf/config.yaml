# The root config. Pick a preset per group (`raster=paper`, `variant=F`, `model/attention=local`) or
# override any key (`world.dt_s=0.1`); `experiment=smoke` runs a named sweep.
defaults:
  - ablate_schema
  - world: default
  - raster: cpu
  - data: smoke
  - model/feature_net: cpu
  - model/attention: none
  - model/bottleneck: none
  - model/posenc: none
  - model/perception: none
  - loss: default
  - optim: adam
  - trainer: cpu
  - tracking: local
  - interpret: default
  - closed_loop: default
  - variant: A
  - experiment: null
  - recipe: default      # one lever of the recipe changed (conf/recipe/), after the experiment: the lever wins
  - shape: default       # one change of the model's or the batch's shape (conf/shape/), likewise
  - _self_

seed: 0
force: false  # retrain even if a FINISHED run with the same config exists
resume: same_code  # a killed run is resumed only by the code that started it (any_code: by any, both recorded)
reuse: any_code  # a FINISHED run of other code is reused, its commit and digest shown (same_code: train anew)

hydra:
  run:
    dir: runs/hydra/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: runs/sweeps/${now:%Y-%m-%d_%H-%M-%S-%f}   # to the microsecond: a folder per launch, never shared
    subdir: ${hydra.job.num}
  job:
    chdir: false
  callbacks:
    sweep:
      _target_: ablate.sweep.callbacks.SweepCallback
