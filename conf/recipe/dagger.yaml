# @package _global_
# expert-labelled recovery data (DAgger): two rounds, at half and three quarters of training, of 32 training scenes driven by the policy, their visited states labelled by the expert; a quarter of every batch from them
# (at 1,000 steps it costs A in closed loop; at trainer.steps=3000 it cuts A's at-fault collisions to 0.025 on validation: docs/findings.md)
data:
  recovery:
    rounds: 2
    scenes: 32
    share: 0.25
    start_frac: 0.5
