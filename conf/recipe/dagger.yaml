# @package _global_
# expert-labelled recovery data (DAgger): two rounds, at half and three quarters of training, of 32 training scenes driven by the policy, their visited states labelled by the expert; a quarter of every batch from them
# (on in experiment=ablation and experiment=recipe, at 3,000 steps: docs/recipe.md, docs/findings.md; at 1,000 steps it
# costs A in closed loop; recipe=no_recovery turns it off. Here for the experiments that lack it)
data:
  recovery:
    rounds: 2
    scenes: 32
    share: 0.25
    start_frac: 0.5
