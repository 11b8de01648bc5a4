# A few hundred samples: enough to look at and to train a smoke run on two cores.
root: runs/cache
workers: 0            # 0: every core
past_dropout: 0.0
perturb_train: 0.0
train: {seed_start: 0, n: 256}
val: {seed_start: 1000000, n: 64}
test: {seed_start: 2000000, n: 64}
