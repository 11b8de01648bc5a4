# @package _global_
# recovery scenes drawn by the kinds the drivers fail: of each round's 32 scenes, a quarter built as parked cars (at fault in 0.22-0.52 of those test scenes at study3's look 1) and a quarter as stop signs (stuck in 0.40-0.60), the other half their seeds' own kinds as before
data:
  recovery:
    kinds: [own, parked_cars, own, stop_sign]
