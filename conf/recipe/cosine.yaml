# @package _global_
# a cosine decay of the learning rate to zero at trainer.steps instead of the paper's exponential decay
optim:
  schedule: cosine
