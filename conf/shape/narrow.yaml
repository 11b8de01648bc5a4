# @package _global_
# 16 feature, attention and AgentRNN channels instead of 32 (the stem stays 16 wide: channels_last needs it)
model:
  feature_net: {out_channels: 16}
  attention_hidden: 16
  agent_hidden: 16
