# The paper's claims (Fig. 6 and its text) and ours, as computed verdicts: `ablate-report --claims`.
# Each row compares variant a with variant b on a per-sample test metric, paired by test scene within each
# seed. effect = mean over seeds of the mean per-scene difference a - b. kind:
#   greater: the claim is effect > 0;  less: effect < 0;  noninferior: effect < margin (a is no worse than b
#   by more than `margin`, in the metric's units).
# The verdict rule is in ablate/sweep/claims.py (and the README): a paired t-test across seeds against the
# claim's boundary (0 or the margin), Holm-corrected across the claims at `alpha`; fewer than `min_seeds`
# seeds is inconclusive.
alpha: 0.05
min_seeds: 3
claims:
  - {claim: "B's attention is denser than F's: S(B) > S(F)", metric: entropy_norm, a: B, b: F, kind: greater}
  - {claim: "B's ADE is worse than A's", metric: ade, a: B, b: A, kind: greater}
  - {claim: "B's FDE is worse than A's", metric: fde, a: B, b: A, kind: greater}
  - {claim: "F's ADE is no worse than A's (margin 0.05 m)", metric: ade, a: F, b: A, kind: noninferior, margin: 0.05}
  - {claim: "D improves on C in ADE", metric: ade, a: D, b: C, kind: less}
  - {claim: "D improves on C in FDE", metric: fde, a: D, b: C, kind: less}
  - {claim: "D improves on C in collision", metric: collision_m2, a: D, b: C, kind: less}
  - {claim: "E improves on D in ADE", metric: ade, a: E, b: D, kind: less}
  - {claim: "E improves on D in FDE", metric: fde, a: E, b: D, kind: less}
  - {claim: "E improves on D in collision", metric: collision_m2, a: E, b: D, kind: less}
  - {claim: "E is sparser than D", metric: entropy_norm, a: E, b: D, kind: less}
  - {claim: "F is sparser than E", metric: entropy_norm, a: F, b: E, kind: less}
  - {claim: "F's ADE costs little against E's (margin 0.05 m)", metric: ade, a: F, b: E, kind: noninferior, margin: 0.05}
  # ours: attention on the true cause, over samples whose cause is not the road itself
  - {claim: "F's attention lies on the cause more than B's (lift, causes other than the road)", metric: cause_lift, a: F, b: B, kind: greater, where: nonroad}
  - {claim: "F's attention peak hits the cause more often than B's (causes other than the road)", metric: cause_hit, a: F, b: B, kind: greater, where: nonroad}
  # closed loop (ablate/drive/): per driven test scene, paired by scene; the score is higher-better
  - {claim: "F drives no worse than A in closed loop (score, margin 0.05)", metric: closed_loop_score, a: A, b: F, kind: noninferior, margin: 0.05}
  - {claim: "F collides at fault no more often than A in closed loop (margin 0.02)", metric: closed_loop_collision_at_fault, a: F, b: A, kind: noninferior, margin: 0.02}
