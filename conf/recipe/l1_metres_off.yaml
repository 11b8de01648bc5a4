# @package _global_
# without the L1 loss in metres on the soft-argmax waypoints (ChauffeurNet's cross-entropy alone)
loss:
  waypoint_l1: 0.0
