# 96^2 -> 24 x 24 x 32 on two cores
width: 16
out_channels: 32
stride: 4
blocks: 1
dilations: [1, 2, 4]
