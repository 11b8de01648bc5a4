# The CPU ablation's data: disjoint seed ranges per split.
root: runs/cache
workers: 0
past_dropout: 0.5     # ChauffeurNet drops the past poses half of the time
perturb_train: 0.5    # and trains on perturbed starts with the expert's recovery as the label
train: {seed_start: 0, n: 8000}
val: {seed_start: 1000000, n: 1000}
test: {seed_start: 2000000, n: 1000}
