# @package _global_
# a linear learning-rate warm-up over the first 100 steps
optim:
  warmup_steps: 100
