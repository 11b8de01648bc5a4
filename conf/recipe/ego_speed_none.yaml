# @package _global_
# ChauffeurNet's input: the ego's speed only through the rendered past poses
model:
  ego_speed: none
