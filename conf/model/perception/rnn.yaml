# @package model
# the object branch: F_O, its attention (atrous in the paper; any ATTENTION kind), PerceptionRNN
perception: rnn
object_attention: atrous
