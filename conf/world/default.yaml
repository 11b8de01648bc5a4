# The procedural world (ablate/world/config.py documents every key; units: m, s, rad).
dt_s: 0.2
past_frames: 5        # the current frame included
future_steps: 10      # K
warmup_s: 3.0         # simulated before the oldest past frame
kinds: [cruise, curve, lead_vehicle, traffic_light, stop_sign, crosswalk, parked_cars, unprotected_turn]
speed_limit_mps: [8.0, 15.0]
lane_width_m: [3.3, 3.8]
distractor_vehicles: [2, 6]
distractor_parked: [1, 3]
distractor_pedestrians: [1, 4]
mix_prob: 0.35        # chance of a second kind in the same scene (a lead vehicle, a curve)
perturb:              # "synthesizing the worst": label = the expert's recovery from a shifted pose
  prob: 0.0
  lateral_m: 1.0
  heading_rad: 0.2
