# @package _global_
# expert-labelled recovery data (DAgger): two rounds, at half and three quarters of training, of 32 training scenes driven by the policy, their visited states labelled by the expert; a quarter of every batch from them
# (at 1,000 steps it costs A in closed loop; with trainer.steps=3000 A and E drive 0.85 on validation, C 0.75, F 0.73, D 0.68:
# docs/recipe.md, docs/findings.md. Not the default: the ablation at that length takes about 4.4 h on two cores)
data:
  recovery:
    rounds: 2
    scenes: 32
    share: 0.25
    start_frac: 0.5
