# @package _global_
# the CPU default as configured (model/feature_net=cpu, batch 16): width 16, 32 feature and hidden channels, stride 4 (24 x 24 cells of 2 m), three context blocks
