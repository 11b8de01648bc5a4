# @package _global_
# A: ChauffeurNet, the baseline every other variant differs from
