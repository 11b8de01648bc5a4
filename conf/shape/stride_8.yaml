# @package _global_
# stride 8 instead of 4 (the paper's): 12 x 12 cells of 4 m, a quarter of the cells for attention and AgentRNN
model:
  feature_net: {stride: 8}
