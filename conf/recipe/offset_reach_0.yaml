# @package _global_
# ChauffeurNet's offsets: trained (and residual to constant velocity) at the waypoint's own cell only, not at its neighbours too
model:
  offset_reach: 0
