# @package _global_
# the speed as a constant state plane of AgentRNN, without the constant-velocity prior
model:
  ego_speed: plane
