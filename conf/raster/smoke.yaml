# The smoke sweep's view: raster=cpu's 48 m x 48 m (38.4 m ahead) at 64 x 64 px, 0.75 m/px - less than half the
# pixels, so the machinery runs in less time; the figures are not the point.
defaults:
  - cpu
  - _self_
size_px: 64
m_per_px: 0.75
line_width_m: 0.75
