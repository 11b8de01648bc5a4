# The paper's view: 80 m x 80 m at 400 x 400 px, 64 m ahead of the ego.
size_px: 400
m_per_px: 0.2
ego_ahead_frac: 0.8
line_width_m: 0.5
groups:
  dense: [roadmap, speed_limit, route, ego_past, ego_box]
  objects: [objects]
