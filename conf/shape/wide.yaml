# @package _global_
# 1.5 x the width: a stem of 24, 48 feature, attention and AgentRNN channels instead of 16 and 32
model:
  feature_net: {width: 24, out_channels: 48}
  attention_hidden: 48
  agent_hidden: 48
