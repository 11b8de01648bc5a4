steps: 40
batch_size: 8
eval_every: 20
threads: 1
channels_last: false
compile: false
