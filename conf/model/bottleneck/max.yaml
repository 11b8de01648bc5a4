# @package model
# the bottleneck with max pooling: z = max_i g_MLP([a_i; v_i]) (not in the paper; `model/bottleneck=max`)
bottleneck: bottleneck
z_dim: 32
pooling: max
