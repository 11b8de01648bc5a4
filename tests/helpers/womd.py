"""Synthetic WOMD scenarios built in code (the dataset's licence forbids committing real ones): every map feature
type, a traffic-light cycle with its stop point, invalid steps, an agent that appears late."""

from __future__ import annotations

import math

from ablate.womd.proto import classes

STEPS, CURRENT, HZ = 91, 10, 10.0  # WOMD: 9.1 s at 10 Hz, the current step 1 s in
C = classes()


def _line(pts, field):
    for x, y in pts:
        field.add(x=x, y=y, z=0.0)


def scenario(i: int = 0, speed_mps: float = 8.0):
    """A straight road east with the SDC on it at x = 0 at the current step; a signal cycling green -> yellow ->
    red on its lane at x = 30 m, a stop sign on the lane beside it at x = 20 m, a crosswalk at x = 15-19 m, a speed
    bump and a driveway; a lead car; a pedestrian on the crosswalk with invalid steps; a car that enters at step 30."""
    s = C["Scenario"](scenario_id=f"synthetic-{i:04d}", current_time_index=CURRENT, sdc_track_index=0)
    s.timestamps_seconds.extend(k / HZ for k in range(STEPS))
    ego = s.tracks.add(id=100 + i, object_type=1)
    x0 = -speed_mps * CURRENT / HZ
    for k in range(STEPS):
        ego.states.add(center_x=x0 + speed_mps * k / HZ, center_y=0.0, center_z=0.0, length=4.8, width=2.0,
                       height=1.6, heading=0.0, velocity_x=speed_mps, velocity_y=0.0, valid=True)
    lead = s.tracks.add(id=200, object_type=1)
    for k in range(STEPS):
        lead.states.add(center_x=25.0 + 6.0 * k / HZ, center_y=0.0, length=4.5, width=1.9, height=1.5, heading=0.0,
                        velocity_x=6.0, valid=True)
    ped = s.tracks.add(id=300, object_type=2)
    for k in range(STEPS):
        ped.states.add(center_x=17.0, center_y=-6.0 + 0.1 * k, length=0.6, width=0.6, height=1.8,
                       heading=math.pi / 2, velocity_y=1.0, valid=k % 7 != 3)  # a step lost every 0.7 s
    late = s.tracks.add(id=400, object_type=1)
    for k in range(STEPS):
        valid = k >= 30
        late.states.add(center_x=-30.0 + 9.0 * (k - 30) / HZ if valid else 0.0, center_y=-3.5 if valid else 0.0,
                        length=4.6 if valid else 0.0, width=1.9 if valid else 0.0, heading=0.0,
                        velocity_x=9.0 if valid else 0.0, valid=valid)
    s.tracks_to_predict.add(track_index=1, difficulty=1)
    s.objects_of_interest.extend([200])
    lane = s.map_features.add(id=1)
    lane.lane.speed_limit_mph = 25.0
    lane.lane.type = 2
    _line([(x, 0.0) for x in range(-100, 31, 2)], lane.lane.polyline)
    lane.lane.exit_lanes.append(2)
    nxt = s.map_features.add(id=2)
    nxt.lane.speed_limit_mph = 35.0
    nxt.lane.type = 2
    _line([(x, 0.0) for x in range(30, 201, 2)], nxt.lane.polyline)
    nxt.lane.entry_lanes.append(1)
    side = s.map_features.add(id=3)
    side.lane.speed_limit_mph = 25.0
    _line([(x, -3.5) for x in range(-100, 201, 2)], side.lane.polyline)
    line = s.map_features.add(id=10)
    line.road_line.type = 1
    _line([(x, -1.75) for x in range(-100, 201, 5)], line.road_line.polyline)
    for fid, y in ((11, 1.9), (12, -5.4)):
        edge = s.map_features.add(id=fid)
        edge.road_edge.type = 1
        _line([(x, y) for x in range(-100, 201, 5)], edge.road_edge.polyline)
    sign = s.map_features.add(id=20)
    sign.stop_sign.lane.append(3)
    sign.stop_sign.position.x, sign.stop_sign.position.y = 20.0, -5.6
    walk = s.map_features.add(id=30)
    _line([(15.0, -6.0), (19.0, -6.0), (19.0, 2.0), (15.0, 2.0)], walk.crosswalk.polygon)
    bump = s.map_features.add(id=31)
    _line([(100.0, -1.7), (101.0, -1.7), (101.0, 1.7), (100.0, 1.7)], bump.speed_bump.polygon)
    drive = s.map_features.add(id=32)
    _line([(120.0, 1.9), (126.0, 1.9), (126.0, 8.0), (120.0, 8.0)], drive.driveway.polygon)
    for k in range(STEPS):  # GO until 3 s, CAUTION until 4 s, then STOP
        state = 6 if k < 30 else 5 if k < 40 else 4
        dyn = s.dynamic_map_states.add()
        ls = dyn.lane_states.add(lane=1, state=state)
        ls.stop_point.x, ls.stop_point.y = 29.0, 0.0
    return s


def shard_bytes(n: int) -> list[bytes]:
    return [scenario(i).SerializeToString() for i in range(n)]
