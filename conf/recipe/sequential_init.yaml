# @package _global_
# initial weights from one stream in build order, not per component: no common random numbers across variants
model:
  init: sequential
