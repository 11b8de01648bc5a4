steps: 100000
batch_size: 32
eval_every: 5000
threads: 8
channels_last: true
compile: false
