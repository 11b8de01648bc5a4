# @package _global_
# C: Attentional Bottleneck (local MLP attention)
defaults:
  - override /model/attention: mlp
  - override /model/bottleneck: bottleneck
