# The CPU ablation's data: disjoint seed ranges per split.
root: runs/cache
workers: 0
# ChauffeurNet's robustness tricks (past-pose dropout, perturbed starts) cost accuracy at the budgets a CPU
# affords (docs/findings.md, the recipe at the ablation budget: lever `robustness`): off by default, one override away
past_dropout: 0.0
perturb_train: 0.0
# departures: the share of training seeds sampled where their expert sets off from rest (recipe=departures)
train: {seed_start: 0, n: 8000, departures: 0.0}
val: {seed_start: 1000000, n: 250}
test: {seed_start: 2000000, n: 1000}
