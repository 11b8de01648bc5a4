# @package _global_
# four rounds of expert-labelled recovery data instead of two (at 1/2, 5/8, 3/4 and 7/8 of training, 32 scenes each): twice the recovery samples, the later ones from a better policy
data:
  recovery:
    rounds: 4
