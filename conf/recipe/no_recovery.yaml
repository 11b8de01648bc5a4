# @package _global_
# no expert-labelled recovery data (data.recovery.rounds 0): imitation of the expert's own drives alone
data:
  recovery:
    rounds: 0
