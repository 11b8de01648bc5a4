# @package _global_
# F: E + positional encoding, the full model
defaults:
  - override /model/attention: atrous
  - override /model/bottleneck: bottleneck
  - override /model/perception: rnn
  - override /model/posenc: fourier
