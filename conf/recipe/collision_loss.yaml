# @package _global_
# ChauffeurNet's collision loss four times as heavy (loss.collision 2.0): the predicted ego boxes overlapping other agents' future boxes
loss:
  collision: 2.0
