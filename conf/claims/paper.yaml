# The paper's claims (Fig. 6 and its text) and ours, as computed verdicts: `ablate-report --claims`.
# Each row compares configuration a with configuration b on a per-sample test metric, paired by test scene within
# each seed. A configuration is a table's row label: a bare variant (`B`) means its preset, a component sweep's row
# names what it changes (`B · attention=atrous`). effect = mean over seeds of the mean per-scene difference a - b. kind:
#   greater: the claim is effect > 0;  less: effect < 0;  noninferior: effect < margin (a is no worse than b
#   by more than `margin`, in the metric's units).
# Verdicts (ablate/report/claims.py): `holds` (one-sided t-test of the per-seed effects against 0 or the margin),
# `contradicted` (significant on the other side, or negligible: a TOST shows |effect| < the metric's sesoi),
# `inconclusive` (neither; the row then says how many seeds would decide it). Each family is corrected within
# itself (Holm); a study that adds seeds (`ablate-decide`) spends each claim's level over its looks
# (Lan-DeMets alpha spending of the type `spending` names), so repeated looks keep the error rate.
#
# The families and the smallest effects of interest were fixed before the study's first seed was trained.
# primary: the paper's headline claims, at most six, each with the sentence it tests; secondary: the rest.
alpha: 0.05
min_seeds: 3
# a study's looks come after 3, 6, 9, ... seeds of at most 12: O'Brien-Fleming-type spending would leave a claim
# 0.0056 x alpha by 6 seeds, Pocock type 0.62 x alpha, so that a clear effect stops the study early
spending: pocock
# smallest effect of interest per metric, in its units: below it, a difference is negligible
sesoi:
  ade: {value: 0.02, reason: "about 10 % of A's test ADE (0.195 m): a smaller change does not move a 2-s plan off its lane"}
  fde: {value: 0.05, reason: "about 10 % of A's test FDE (0.465 m), the same share as ADE's"}
  collision_m2: {value: 0.0005, reason: "half of A's mean overlap (0.001 m2, a 3 cm x 3 cm patch); a box is 8 m2"}
  entropy_norm: {value: 0.05, reason: "5 % of the uniform map's S/log l (1.0): a change no picture shows"}
  cause_lift: {value: 0.5, reason: "half of a uniform map's lift (1.0) over the cause's area share"}
  cause_hit: {value: 0.05, reason: "5 percentage points of peaks on the cause"}
claims:
  # primary: the abstract's and section 4's headline findings
  - {claim: "B's attention is denser than F's: S(B) > S(F)", metric: entropy_norm, a: B, b: F, kind: greater,
     family: primary, paper: "our attention maps result in much sparser (and thus more interpretable) visualization of the internal states than a baseline visual attention model"}
  - {claim: "B's ADE is worse than A's", metric: ade, a: B, b: A, kind: greater, family: primary,
     paper: "the incorporation of visual attention for improving the interpretability of the baseline model degrades its performance as measured by the larger ADE and FDE numbers"}
  # the margin is ADE's sesoi: a cost below the smallest effect of interest is "no cost"
  - {claim: "F's ADE is no worse than A's (margin 0.02 m)", metric: ade, a: F, b: A, kind: noninferior, margin: 0.02,
     family: primary, paper: "it adds this transparency at no cost to model accuracy"}
  - {claim: "D improves on C in ADE", metric: ade, a: D, b: C, kind: less, family: primary,
     paper: "this co-training [with PerceptionRNN] indeed provides improvements in all metrics"}
  - {claim: "E is sparser than D", metric: entropy_norm, a: E, b: D, kind: less, family: primary,
     paper: "this model [atrous] achieves better ADE, FDE, and Collision numbers while also improving the sparsity of the attention map"}
  - {claim: "F is sparser than E", metric: entropy_norm, a: F, b: E, kind: less, family: primary,
     paper: "The attention maps become more sparse [with positional encoding]"}
  # secondary: the paper's other claims
  - {claim: "B's FDE is worse than A's", metric: fde, a: B, b: A, kind: greater, family: secondary,
     paper: "degrades its performance as measured by the larger ADE and FDE numbers"}
  - {claim: "D improves on C in FDE", metric: fde, a: D, b: C, kind: less, family: secondary,
     paper: "this co-training indeed provides improvements in all metrics"}
  - {claim: "D improves on C in collision", metric: collision_m2, a: D, b: C, kind: less, family: secondary,
     paper: "this co-training indeed provides improvements in all metrics"}
  - {claim: "E improves on D in ADE", metric: ade, a: E, b: D, kind: less, family: secondary,
     paper: "this model achieves better ADE, FDE, and Collision numbers"}
  - {claim: "E improves on D in FDE", metric: fde, a: E, b: D, kind: less, family: secondary,
     paper: "this model achieves better ADE, FDE, and Collision numbers"}
  - {claim: "E improves on D in collision", metric: collision_m2, a: E, b: D, kind: less, family: secondary,
     paper: "this model achieves better ADE, FDE, and Collision numbers"}
  - {claim: "F's ADE costs little against E's (margin 0.05 m)", metric: ade, a: F, b: E, kind: noninferior, margin: 0.05,
     family: secondary, paper: "the motion generation regression performance slightly degrade (but is still better than the original model)"}
  # ours: attention on the true cause, over samples whose cause is not the road itself
  - {claim: "F's attention lies on the cause more than B's (lift, causes other than the road)", metric: cause_lift,
     a: F, b: B, kind: greater, where: nonroad, family: secondary}
  - {claim: "F's attention peak hits the cause more often than B's (causes other than the road)", metric: cause_hit,
     a: F, b: B, kind: greater, where: nonroad, family: secondary}
  # closed loop (ablate/drive/): per driven test scene, paired by scene; the score is higher-better
  - {claim: "F drives no worse than A in closed loop (score, margin 0.05)", metric: closed_loop_score, a: A, b: F,
     kind: noninferior, margin: 0.05, family: secondary}
  - {claim: "F collides at fault no more often than A in closed loop (margin 0.02)", metric: closed_loop_collision_at_fault,
     a: F, b: A, kind: noninferior, margin: 0.02, family: secondary}
