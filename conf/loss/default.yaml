# ChauffeurNet's losses (ablate/losses.py); every term is reported whatever its weight
waypoint: 1.0
offset: 5.0
heading: 1.0
speed: 0.2
box: 1.0
collision: 0.5
onroad: 0.5
geometry: 0.5
perception: 1.0
entropy: 0.0
waypoint_l1: 0.5     # L1 in metres on the soft-argmax waypoints (not in the paper: docs/recipe.md)
waypoint_sigma: 0.0  # > 0: Gaussian waypoint targets of this many cells
