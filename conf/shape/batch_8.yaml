# @package _global_
# batch 8 instead of 16: twice the steps in the same time, each on half the samples
trainer:
  batch_size: 8
