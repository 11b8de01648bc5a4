# @package _global_
# B: + visual attention
defaults:
  - override /model/attention: mlp
