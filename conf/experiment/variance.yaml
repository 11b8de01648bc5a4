# @package _global_
# Fewer seeds for the same answer: the per-seed SD of two paired effects (B - A in ADE, E - D in S/log l) with and
# without each variance-reduction lever, 6 seeds, at the ablation's settings:
#   ablate-train experiment=variance
#   ablate-report --export-bundle docs/results/variance
#   ablate-report --variance docs/variance.md --bundle docs/results/variance
# recipe=default is the ablation's own configuration (common random numbers on): its runs are the ablation
# study's, reused by config hash. sequential_init turns common random numbers off; average_last averages weights.
defaults:
  - ablation
hydra:
  sweeper:
    params:
      variant: E,D,B,A
      recipe: default,sequential_init,average_last
      seed: 0,1,2,3,4,5
