# Fewer seeds for the same answer (docs/variance.md): the per-seed SD of two paired effects, B - A in ADE and
# E - D in S/log l, with and without each variance-reduction lever, 6 seeds of each arm. Each lever is a recipe file
# (conf/recipe/): `sequential_init` turns common random numbers off, `average_last` averages the last 200 steps'
# weights; the bare variants are the ablation's own configuration (common random numbers on). The study trains
# every arm's 6 seeds, keeps its finished runs in its bundle as it goes and resumes from it:
#   ablate-decide experiment=ablation claims=conf/claims/variance.yaml bundle=docs/results/variance max_seeds=6 seeds_per_round=6
#   ablate-report --variance docs/variance.md --bundle docs/results/variance
# Its verdicts are a by-product; the table is docs/variance.md. Same alpha, spending and sesoi as the paper's claims.
alpha: 0.05
min_seeds: 6
spending: pocock
sesoi:
  ade: {value: 0.02, reason: "as in conf/claims/paper.yaml: about 10 % of A's test ADE"}
  entropy_norm: {value: 0.05, reason: "as in conf/claims/paper.yaml: 5 % of the uniform map's S/log l"}
claims:
  - {claim: "B − A in ADE", metric: ade, a: B, b: A, kind: greater}
  - {claim: "E − D in S/log l", metric: entropy_norm, a: E, b: D, kind: less}
  - {claim: "B − A in ADE, common random numbers off", metric: ade, a: "B · recipe=sequential_init",
     b: "A · recipe=sequential_init", kind: greater}
  - {claim: "E − D in S/log l, common random numbers off", metric: entropy_norm, a: "E · recipe=sequential_init",
     b: "D · recipe=sequential_init", kind: less}
  - {claim: "B − A in ADE, weights averaged", metric: ade, a: "B · recipe=average_last", b: "A · recipe=average_last",
     kind: greater}
  - {claim: "E − D in S/log l, weights averaged", metric: entropy_norm, a: "E · recipe=average_last",
     b: "D · recipe=average_last", kind: less}
