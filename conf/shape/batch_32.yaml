# @package _global_
# batch 32 instead of 16: half the steps in the same time, each on twice the samples
trainer:
  batch_size: 32
