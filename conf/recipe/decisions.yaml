# @package _global_
# decisions drawn more often (data.decision_weight, 3 times): training samples where the expert's plan departs from constant velocity by more than 1 m (braking, yielding, nudging, setting off)
data:
  decision_weight: 3.0
