# @package _global_
# 3 x 3 gate convolutions in AgentRNN / PerceptionRNN (about 3x the cost of the 1 x 1 gates)
model:
  rnn_kernel: 3
