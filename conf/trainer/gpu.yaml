# a GPU: bf16 autocast, channels_last; on a machine without one (device auto) it trains on the CPU in fp32
steps: 100000
batch_size: 32
eval_every: 5000
threads: 8
device: auto
precision: bf16
channels_last: true
compile: false
