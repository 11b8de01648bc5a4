# @package _global_
# departures mined: half the training seeds sampled where their expert sets off from rest in its 10-s episode (stop signs, crosswalks, lights turning green), where it does; validation and test stay at t = 0
data:
  train:
    departures: 0.5
