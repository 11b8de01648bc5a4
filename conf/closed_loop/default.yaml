# Closed-loop evaluation (ablate/drive/): each trained run drives the first `scenes` test scenes for
# `horizon_s`, with the expert and constant velocity driven beside it as references. `ablate-drive` runs it
# on its own. Off by default; experiment=ablation and experiment=smoke turn it on.
enabled: false
scenes: 200
horizon_s: 8.0
track_step: 2
stuck_s: 3.0
batch: 50
references: [expert, cv]
counterfactuals: 20   # scenes driven again without their cause at t = 0 (ablate/drive/causes.py)
strips: true          # models with attention: a strip of the panel scene of every kind, driven (closed_loop/drives/)
strip_every: 5
