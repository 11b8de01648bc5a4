# @package _global_
# ChauffeurNet's robustness: past-pose dropout half of the time, perturbed starts with the expert's recovery
data:
  past_dropout: 0.5
  perturb_train: 0.5
