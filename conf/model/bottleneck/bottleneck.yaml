# @package model
# z = pool_i g_MLP([a_i; v_i]) over attended features; F_S from the dense subset S
bottleneck: bottleneck
z_dim: 32
pooling: mean
