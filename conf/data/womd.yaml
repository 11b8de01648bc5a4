# Logged scenes from the Waymo Open Motion Dataset instead of the procedural world (docs/womd.md):
#   ablate-data build data=womd data.womd.path=<a shard, a folder of them or a glob>
#   ablate-train experiment=ablation data=womd data.recovery.rounds=0 data.womd.path=...   (a log has no expert to label recovery data)
# Every split reads data.womd.path, split by a hash of scenario_id (val_share, test_share), unless it is given its
# own shards (data.womd.train=..., val=..., test=...). n caps each split: its first n scenarios that convert
# (data.train.n=1000000 takes every training scenario).
# Causes are unknown in a log: every cause metric is n/a, never zero.
source: womd
# the ablation's split sizes (data/default.yaml), as caps
train: {n: 8000}
val: {n: 250}
test: {n: 1000}
