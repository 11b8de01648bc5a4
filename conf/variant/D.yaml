# @package _global_
# D: C + PerceptionRNN
defaults:
  - override /model/attention: mlp
  - override /model/bottleneck: bottleneck
  - override /model/perception: rnn
