# 400^2 -> 50 x 50 x 128
width: 32
out_channels: 128
stride: 8
blocks: 2
dilations: [1, 2, 4, 8]
