# @package _global_
# the CPU default as configured (model/feature_net=cpu, batch 16): width 16, 32 feature and hidden channels, stride 8 (12 x 12 cells of 4 m), three context blocks
