# the smallest that still learns: tests and the smoke sweep
width: 8
out_channels: 8
stride: 4
blocks: 1
dilations: [1]
