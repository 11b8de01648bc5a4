# Small enough for two CPU cores: 96 px at 0.5 m/px = 48 m, 38.4 m ahead; a car is ~9 x 4 px.
size_px: 96
m_per_px: 0.5
ego_ahead_frac: 0.8
line_width_m: 0.5
groups:
  dense: [roadmap, speed_limit, route, ego_past, ego_box]   # S
  objects: [objects]                                         # O
