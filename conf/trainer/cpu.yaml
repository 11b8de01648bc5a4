steps: 3000
batch_size: 16
eval_every: 500
threads: 2
channels_last: true   # ~1.2x (docs/throughput.md); a model torch crashes on under it trains contiguous, with a warning
compile: false
