# @package _global_
# stride 4 instead of 8: 24 x 24 cells of 2 m, four times the cells for attention and AgentRNN (the CPU default before docs/shapes.md)
model:
  feature_net: {stride: 4}
