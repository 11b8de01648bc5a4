# @package _global_
# test, drive and save the last step's weights, not the mean over the last 200 steps that experiment=ablation and experiment=recipe keep
trainer:
  average_last: 0
