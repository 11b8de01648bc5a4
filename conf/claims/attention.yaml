# The paper's claims (paper.yaml) and the attention's faithfulness beside them, for a study started after every run
# logs the faithfulness measures (ablate/interpret/faithful.py): `ablate-decide ... claims=conf/claims/attention.yaml`.
# A study's families are fixed before its first seed: the claims below join the secondary family of such a study,
# never one already under way.
extends: paper.yaml
sesoi:
  faith_gain_m: {value: 0.05, reason: "5 cm of mean waypoint change: the plan's own resolution is 0.5 m per cell, a tenth of it"}
  cause_lift_over_baseline: {value: 0.25, reason: "a quarter of the better trivial map's mass on the cause"}
claims:
  - {claim: "F's attention is more faithful than B's (deleting what its peak is on moves its plan more)", metric: faith_gain_m,
     a: F, b: B, kind: greater, family: secondary}
  - {claim: "F's attention beats the trivial maps by more than B's (lift over the better of uniform and the road ahead)",
     metric: cause_lift_over_baseline, a: F, b: B, kind: greater, family: secondary}
