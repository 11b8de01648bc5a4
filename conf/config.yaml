# The root config. Pick a preset per group (`raster=paper`) or override any key (`world.dt_s=0.1`).
defaults:
  - ablate_schema
  - world: default
  - raster: cpu
  - data: smoke
  - _self_
