# @package _global_
# E: D + atrous spatial attention
defaults:
  - override /model/attention: atrous
  - override /model/bottleneck: bottleneck
  - override /model/perception: rnn
