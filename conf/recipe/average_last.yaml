# @package _global_
# test, drive and save the mean of the weights over the last 200 steps instead of the last step's (experiment=ablation and experiment=recipe have it on)
trainer:
  average_last: 200
