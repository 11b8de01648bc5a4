"""The expert's invariants over hundreds of seeds, and the checker that proves them."""

import numpy as np
import pytest

from ablate.world import KINDS, WorldConfig, generate
from helpers.invariants import violations


@pytest.mark.parametrize("seeds", [range(10), pytest.param(range(10, 40), marks=pytest.mark.slow)], ids=["first", "more"])
@pytest.mark.parametrize("kind", KINDS)
def test_expert_invariants_hold(kind, world, seeds):
    """40 seeds of each kind: the first 10 in the fast tier, the rest in the slow one."""
    bad = {}
    for seed in seeds:
        v = violations(generate(seed, world, kind))
        if v:
            bad[seed] = v
    assert not bad, f"{kind}: {bad}"


@pytest.mark.slow  # seconds: the fast tier stays under two minutes
def test_invariants_hold_for_mixed_scenes_with_more_traffic():
    cfg = WorldConfig(distractor_vehicles=[6, 10], distractor_pedestrians=[4, 6], mix_prob=0.8)
    bad = {s: v for s in range(1000, 1080) if (v := violations(generate(s, cfg)))}
    assert not bad


def _first(kind, world, pred, seeds=range(200)):
    for s in seeds:
        sc = generate(s, world, kind)
        if pred(sc):
            return sc
    raise AssertionError(f"no {kind} scene matched")


def test_checker_flags_a_red_light_run(world):
    sc = _first("traffic_light", world, lambda s: s.mode == "red")
    assert not violations(sc)
    line = next(l for l in sc.map.stop_lines if l.lane_id == sc.spec.ego.route[0] and l.light_id is not None)
    red = [k for k in range(1, len(sc.sim.times)) if sc.light_state(line.light_id, k) == 2]
    k = red[len(red) // 2]
    front_to_centre = sc.ego_dims[0] / 2
    sc.sim.ego_s[:k] = line.s_m - front_to_centre - 1.0  # before the line ...
    sc.sim.ego_s[k:] = line.s_m - front_to_centre + 1.0  # ... and past it while red
    assert any("red light" in v for v in violations(sc))


def test_checker_flags_overlap_and_speeding(world):
    sc = _first("lead_vehicle", world, lambda s: s.mode == "stopped")
    lead = next(k for k, tp in enumerate(sc.sim.types) if tp == "vehicle" and k > 0 and sc.sim.tracks[k, 0, 3] == 0.0)
    sc.sim.tracks[0, -1, :3] = sc.sim.tracks[lead, -1, :3]
    sc.sim.tracks[0, 3, 3] = 40.0
    v = violations(sc)
    assert any("overlaps" in x for x in v) and any("above the limit" in x for x in v)


@pytest.mark.slow  # seconds: the fast tier stays under two minutes
def test_expert_stops_at_red_and_at_stop_signs(world):
    red = [generate(s, world, "traffic_light") for s in range(60)]
    stopped = [s for s in red if s.mode == "red" and s.ego_future[:, 3].min() < 0.05]
    assert stopped, "no red-light scene has the expert at rest"
    assert all(any(c.kind == "traffic_light" for c in s.causes) for s in stopped if s.ego_pose[3] > 0.5)
    sign = [generate(s, world, "stop_sign") for s in range(60)]
    def stop_then_go(v):
        k = int(np.argmax(v < 0.05))
        return v[k] < 0.05 and v[k:].max() > 1.0

    go = [s for s in sign if stop_then_go(s.sim.tracks[0, :, 3])]
    assert go, "no stop-sign scene shows a full stop, then go"


@pytest.mark.slow
def test_expert_nudges_around_parked_cars_or_stops_behind(world):
    nudged = stopped_behind = 0
    for s in range(80):
        sc = generate(s, world, "parked_cars")
        if not any(c.kind == "parked_car" for c in sc.causes):
            continue
        d = sc.sim.route.project(sc.sim.tracks[0, :, :2])[1]
        lane_centre_d = 0.0
        if (d - lane_centre_d).max() > 0.5:
            nudged += 1
        elif sc.ego_future[:, 3].min() < sc.ego_pose[3] - 1.0:
            stopped_behind += 1
    assert nudged > 0 and stopped_behind > 0, (nudged, stopped_behind)


@pytest.mark.slow  # seconds: the fast tier stays under two minutes
def test_unprotected_turn_yields_to_oncoming_traffic(world):
    scenes = [generate(s, world, "unprotected_turn") for s in range(60)]
    yielding = [sc for sc in scenes if any(c.kind == "oncoming_vehicle" for c in sc.causes)]
    assert yielding
    for sc in yielding:  # the same scene without the oncoming traffic: nothing to yield to, and it drives faster
        free = sc.counterfactual(remove=["vehicles"])
        assert not any(c.kind == "oncoming_vehicle" for c in free.causes)
        assert free.ego_future[:, 3].mean() > sc.ego_future[:, 3].mean() + 0.3, sc.spec.seed


def test_every_sample_states_its_causes(world):
    for s in range(40):
        sc = generate(s, world)
        assert sc.causes, s
        for c in sc.causes:
            assert c.polygons and all(p.ndim == 2 and p.shape[1] == 2 and len(p) >= 3 for p in c.polygons)
    free = generate(0, world, "cruise")
    assert [c.kind for c in free.causes] == ["road"]


def test_perturbed_start_is_labelled_with_the_recovery(world):
    cfg = WorldConfig(perturb={"prob": 1.0, "lateral_m": 1.0, "heading_rad": 0.15})
    recovered = 0
    for s in range(20):
        sc = generate(s, cfg, "cruise")
        dd, _ = sc.spec.perturb
        d_now = sc.sim.route.project(sc.ego_pose[None, :2])[1][0]
        d_end = sc.sim.route.project(sc.ego_future[-1:, :2])[1][0]
        base = generate(s, world, "cruise")
        d_base = base.sim.route.project(base.ego_pose[None, :2])[1][0]
        assert abs(d_now - d_base - dd) < 0.05  # the current pose carries the perturbation
        if abs(dd) > 0.3:
            recovered += abs(d_end - d_base) < abs(d_now - d_base)
        past = sc.sim.route.project(sc.ego_past[:, :2])[1] - d_base
        assert np.all(np.abs(np.diff(past)) <= abs(dd) * 0.6 + 1e-6)  # smoothed into the past, no jump
    assert recovered >= 5
