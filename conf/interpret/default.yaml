# The interpretability pass after training (variants with attention): see ablate/interpret/.
enabled: true
panel_seed: 3000000   # panel scene j of kind i: seed panel_seed + j*100 + i; episode e: + 50 + e
per_kind: 1
episodes: 2
episode_s: 4.0
strip_every: 2
counterfactuals: 32
pairs_shown: 6
failures: 6
tile_px: 192
