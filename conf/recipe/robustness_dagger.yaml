# @package _global_
# robustness and dagger together: past-pose dropout and perturbed starts, and two rounds of expert-labelled recovery data
data:
  past_dropout: 0.5
  perturb_train: 0.5
  recovery:
    rounds: 2
    scenes: 32
    share: 0.25
    start_frac: 0.5
