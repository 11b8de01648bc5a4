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
