# @package _global_
# the waypoint target as a Gaussian of one cell around the expert's waypoint instead of its one cell
loss:
  waypoint_sigma: 1.0
