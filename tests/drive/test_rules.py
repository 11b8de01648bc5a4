"""Each rule fires on a hand-made trajectory that breaks exactly that rule, and on no other; the expert breaks none.

A hand-made drive is the expert's drive of a scene with the ego's recorded track replaced from t = 0 on (the
other agents as they moved for the expert): the rules read only the record, so this is what they judge."""

import numpy as np
import pytest

from ablate.drive.rollout import Drive, Expert, run
from ablate.drive.rules import RULES, judge
from ablate.world import WorldConfig
from ablate.world.geometry import box_corners, convex_overlap
from ablate.world.scenarios import build_spec

QUIET = WorldConfig(distractor_vehicles=[0, 0], distractor_parked=[0, 0], distractor_pedestrians=[0, 0], mix_prob=0.0)
HORIZON_S = 8.0


def expert(seed: int, kind: str, cfg: WorldConfig = QUIET) -> Drive:
    return run([build_spec(seed, cfg, kind)], cfg, Expert(), HORIZON_S)[0]


def handmade(seed: int, kind: str, s_of_t, d_of_t=lambda t: 0.0 * t, cfg: WorldConfig = QUIET) -> dict[str, float]:
    """The rules on a drive whose ego follows arc length s(t) and offset d(t) (t in s from 0) along its route."""
    drive, reference = expert(seed, kind, cfg), expert(seed, kind, cfg)
    t = drive.dt * np.arange(drive.step - drive.now + 1)
    s, d = s_of_t(t) + drive.ego_s_track[drive.now], d_of_t(t)
    x, y, h = drive.ego.path.pose(s, d)
    yaw = h + np.arctan(np.gradient(d, s)) if np.ptp(s) > 0 else h
    v = np.gradient(s, drive.dt)
    drive.tracks[0, drive.now :] = np.stack([x, y, yaw, v], 1)
    return judge(drive, reference)


def fired(metrics: dict[str, float]) -> set[str]:
    return {r for r in RULES if metrics[r]}


@pytest.mark.slow  # seconds: the fast tier stays under two minutes
def test_the_expert_breaks_no_rule_on_every_kind():
    for kind in ("cruise", "curve", "lead_vehicle", "traffic_light", "stop_sign", "crosswalk", "parked_cars",
                 "unprotected_turn"):
        for seed in range(4):
            cfg = WorldConfig()
            d = expert(seed, kind, cfg)
            m = judge(d, d)
            assert fired(m) == set() and m["progress"] == 1.0, (kind, seed, fired(m))


def _first(kind: str, ok) -> int:
    return next(seed for seed in range(200) if ok(build_spec(seed, QUIET, kind)))


def test_running_a_red_light():
    """At the speed it has at t = 0, the ego reaches the stop line while the light is red (checked here from the
    light's own schedule), and keeps going."""
    def red_on_arrival(spec):
        d = Drive(spec, QUIET, HORIZON_S)
        v = max(d.tracks[0, d.now, 3], 6.0)
        for s_line, line in d.ego.stops:
            if line.light_id is None:
                continue
            t = (s_line - d.ego_s_track[d.now] - d.ego.L / 2) / v
            light = spec.map.lights[line.light_id]
            if 0.5 < t < HORIZON_S - 1.0 and light.state(t) == light.state(t + 0.2) == "red":
                return True
        return False

    seed = _first("traffic_light", red_on_arrival)
    d0 = Drive(build_spec(seed, QUIET, "traffic_light"), QUIET, HORIZON_S)
    v = max(d0.tracks[0, d0.now, 3], 6.0)
    assert fired(handmade(seed, "traffic_light", lambda t: v * t)) == {"red_light"}


def test_rolling_through_a_stop_sign():
    seed = _first("stop_sign", lambda spec: spec.ego.v0_mps > 8.0)
    assert fired(handmade(seed, "stop_sign", lambda t: 6.0 * t)) == {"stop_sign"}


def test_hitting_a_parked_car():
    """Straight on at d = 0 where the expert nudges around a parked car in the lane."""
    seed = _first("parked_cars", lambda spec: len(spec.agents) == 1)
    m = handmade(seed, "parked_cars", lambda t: 8.0 * t)
    assert fired(m) == {"collision", "collision_at_fault"}


def test_leaving_the_road():
    """A drift to the right by 1.5 m: the ego's right side leaves the road, its centre stays near its lane."""
    m = handmade(1, "cruise", lambda t: 8.0 * t, lambda t: -1.5 * np.clip(t / 3.0, 0.0, 1.0))
    assert fired(m) == {"offroad"}


def test_speeding():
    spec = build_spec(1, QUIET, "cruise")
    limit = min(spec.map.lanes[lid].speed_limit_mps for lid in spec.ego.route)
    assert fired(handmade(1, "cruise", lambda t: (limit + 2.0) * t)) == {"speeding"}


def test_standing_still_on_a_free_road_is_stuck():
    m = handmade(1, "cruise", lambda t: 0.0 * t)
    assert fired(m) == {"stuck"} and m["progress"] < 0.05


def test_driving_onto_a_crosswalk_a_pedestrian_is_crossing():
    kind = "crosswalk"
    """The expert waits for a crossing pedestrian; a constant 3 m/s drives onto the crosswalk while they cross
    (and may hit them: nothing else fires)."""
    def crossing_ahead(spec):
        return spec.mode == "crossing" and spec.ego.v0_mps > 5.0

    seed = _first(kind, crossing_ahead)
    rules = fired(handmade(seed, kind, lambda t: 3.0 * t))
    assert "crosswalk_yield" in rules and rules <= {"crosswalk_yield", "collision", "collision_at_fault"}, rules


def test_a_contact_between_two_recorded_steps_is_a_collision():
    """A car crossing the ego's path at speed can sit clear of it at both recorded steps and still pass through its
    box in between: the collision is found between the samples, at the right time, with the right agent."""
    from ablate.drive.rollout import contact

    dims = np.array([[4.6, 1.9], [4.6, 1.9]])
    tracks = np.zeros((2, 3, 4))
    tracks[0, :, 3] = 0.0  # the ego stands at the origin, heading east
    tracks[1, :, :] = [[2.0, -4.0, np.pi / 2, 30.0], [2.0, 4.0, np.pi / 2, 30.0], [2.0, 10.0, np.pi / 2, 30.0]]
    assert not convex_overlap(box_corners(*tracks[0, 0, :3], 4.6, 1.9)[None],
                              box_corners(tracks[1, :2, 0], tracks[1, :2, 1], tracks[1, :2, 2], 4.6, 1.9)).any()
    frac, j = contact(tracks, dims, 0)
    assert j == 1 and 0 < frac < 1
    assert contact(tracks, dims, 1) is None  # from y = 4 on it has gone by


@pytest.mark.slow  # seconds
@pytest.mark.parametrize("seed", [2000180, 2000234])
def test_the_expert_breaks_no_rule_where_it_touched_others_between_steps(seed):
    """Two test scenes where the expert touched another agent between the 5 Hz steps, seen only once contact was
    looked for between them: a sidewalk pedestrian walking across the side road the ego turned into (walks now end
    at the kerb), and a left turn that went on after creeping past the point where it still yielded (it yields
    until it can no longer stop before the conflict)."""
    cfg = WorldConfig()
    d = run([build_spec(seed, cfg, None)], cfg, Expert(), HORIZON_S)[0]
    assert d.end is None and fired(judge(d, d)) == set()


def test_a_drive_is_judged_on_the_poses_it_recorded_not_after_its_end():
    """A drive that ended early (off the road) has no poses after its end: the collision rule must not meet
    anything there. The drive stops at its first contact, so the rule and the drive's end agree on every drive."""
    from ablate.drive.rollout import ConstantVelocity

    cfg = WorldConfig()
    specs = [build_spec(seed, cfg, kind) for seed in range(2_000_000, 2_000_004) for kind in ("curve", "parked_cars")]
    ref = run(specs, cfg, Expert(), HORIZON_S)
    drives = run(specs, cfg, ConstantVelocity(), HORIZON_S)
    assert {d.end for d in drives} >= {"offroad", "collision"}
    assert [judge(d, r)["collision"] for d, r in zip(drives, ref)] == [float(d.end == "collision") for d in drives]
