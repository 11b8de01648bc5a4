# @package _global_
# group norm instead of batch norm inside the atrous attention (BatchNorm at batch 16 on a CPU)
model:
  attention_norm: group
