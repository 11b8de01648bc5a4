steps: 3000
batch_size: 16
eval_every: 500
threads: 2
channels_last: false
compile: false
