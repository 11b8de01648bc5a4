"""The closed-loop rollout: the expert reproduces its open loop exactly, a plan is followed within the expert's
bounds, the other agents react to where the ego really is, and lockstep batching changes nothing."""

import numpy as np
import pytest

from ablate.drive.rollout import ConstantVelocity, Drive, Expert, Replay, TrackedExpert, run
from ablate.drive.rules import judge
from ablate.raster.render import to_ego_frame
from ablate.world import KINDS, WorldConfig
from ablate.world.scenarios import build_spec
from ablate.world.sim import simulate

CFG = WorldConfig()
HORIZON_S = 8.0


def specs(n_per_kind: int = 1, first: int = 0):
    return [build_spec(first + i, CFG, kind) for kind in KINDS for i in range(n_per_kind)]


def test_the_expert_in_closed_loop_is_its_open_loop_exactly():
    sp = specs()
    for spec, d in zip(sp, run(sp, CFG, Expert(), HORIZON_S)):
        open_loop = simulate(spec, CFG, HORIZON_S - CFG.horizon_s)  # its run covers the same time grid
        assert d.end is None and d.step == len(d.times) - 1, (spec.kind, d.end)
        assert np.array_equal(open_loop.tracks[:, : d.step + 1], d.tracks[:, : d.step + 1]), spec.kind
        assert open_loop.binding[: d.step] == d.binding, spec.kind


def test_the_expert_s_own_track_as_plans_is_followed_closely():
    """Replaying the expert's drive as plans, through the controller and the bounds: within half a metre. The
    expert drives a plan's length past the replay, so that no plan runs off the end of its track (a padded plan
    stands still at the end, and a long preview would brake for it)."""
    sp = specs()
    expert = run(sp, CFG, Expert(), HORIZON_S + CFG.future_steps * CFG.dt_s)
    replay = run(sp, CFG, Replay({(d.spec.seed, d.spec.kind): d.tracks[0] for d in expert}), HORIZON_S)
    for e, r in zip(expert, replay):
        err = np.linalg.norm(e.tracks[0, e.now : r.step + 1, :2] - r.tracks[0, r.now : r.step + 1, :2], axis=1)
        assert r.end is None and err.max() < 0.5, (e.spec.kind, r.end, err.max())


class Wants:
    """A policy that asks for the same plan every step."""

    name = "wants"

    def __init__(self, plan):
        self.plan_ = np.asarray(plan, dtype=np.float64)

    def plan(self, drives):
        return [self.plan_] * len(drives)


def test_a_plan_beyond_the_vehicle_s_bounds_is_driven_within_them():
    K = CFG.future_steps
    leap = Wants(np.stack([60.0 * np.arange(1, K + 1), 25.0 * np.arange(1, K + 1)], 1))  # far ahead, hard left
    e = CFG.expert
    for d in run(specs(first=3)[:3], CFG, leap, 3.0):
        ego = d.tracks[0, d.now : d.step + 1]
        a = np.diff(ego[:, 3]) / CFG.dt_s
        assert a.max() <= e.accel_max_mps2 + 1e-9 and (np.abs(np.diff(a)) / CFG.dt_s <= e.jerk_max_mps3 + 1e-6).all()
        dist = np.maximum(ego[:-1, 3] * CFG.dt_s, 1e-3)
        kappa = np.diff(np.unwrap(ego[:, 2])) / dist
        assert (np.abs(kappa[ego[:-1, 3] > 1.0]) <= e.curvature_max_1pm + 0.02).all()


def _starts(drive, k):
    """When pedestrian k steps onto its crosswalk after t = 0 (s), or None."""
    c = drive.crossing[k][drive.now :]
    return float(np.argmax(c)) * drive.dt if c.any() else None


def test_pedestrians_waiting_for_the_ego_cross_sooner_when_it_stops_sooner():
    """A pedestrian waits while a vehicle is committed to their crosswalk. An ego that brakes to a stop from t = 0
    (where the expert drove on) never makes them wait longer, and in some scene lets them go sooner."""
    stop = Wants(np.zeros((CFG.future_steps, 2)))
    sooner = 0
    for seed in range(60):
        spec = build_spec(seed, CFG, "crosswalk")
        peds = [k for k, a in enumerate(spec.agents, start=1) if a.crosswalk is not None and (a.want_cross_at_s or 0) > 0.2]
        if not peds:
            continue
        expert, stopped = run([spec], CFG, Expert(), HORIZON_S)[0], run([spec], CFG, stop, HORIZON_S)[0]
        for k in peds:
            te, ts = _starts(expert, k), _starts(stopped, k)
            assert ts is not None and (te is None or ts <= te), (seed, te, ts)
            sooner += te is None or ts < te
    assert sooner > 0


def test_lockstep_batches_drive_exactly_as_one_scene_at_a_time():
    sp = specs()[:5]
    alone = run(sp, CFG, ConstantVelocity(), HORIZON_S, batch=1)
    together = run(sp, CFG, ConstantVelocity(), HORIZON_S, batch=5)
    for a, b in zip(alone, together):
        assert a.end == b.end and np.array_equal(a.tracks, b.tracks)


def test_the_closed_loop_counterfactual_changes_exactly_the_removed_element():
    """Driven without its lead vehicle (history kept), the scene's first input differs from the original's only in
    the object channels, only where that vehicle was; every other agent's past is the same."""
    from ablate.drive.causes import removable, without
    from ablate.drive.rollout import Drive
    from ablate.raster import RasterConfig
    from ablate.raster.channels import channel_names
    from ablate.raster.render import Renderer
    from ablate.world.geometry import box_corners

    raster = RasterConfig()
    spec = next(s for s in (build_spec(seed, CFG, "lead_vehicle") for seed in range(40))
                if (c := removable(run([s], CFG, Expert(), 1.0)[0])) and c[0] == "vehicle")
    kind, oid = removable(run([spec], CFG, Expert(), 1.0)[0])
    base, cf = Drive(spec, CFG, HORIZON_S), Drive(without(spec, kind, oid), CFG, HORIZON_S, past=spec)
    gone = 1 + [a.id for a in spec.agents].index(oid)
    keep = [k for k in range(len(base.agents)) if k != gone]
    assert np.array_equal(base.tracks[keep, : base.now + 1], cf.tracks[:, : cf.now + 1])
    a, b = (Renderer(d.view(), raster).render(targets=False).inputs for d in (base, cf))
    names = channel_names(CFG.past_frames)
    changed = {names[c] for c in range(len(names)) if not np.array_equal(a[c], b[c])}
    assert changed and all(n.startswith("objects") for n in changed), changed
    # where they differ, the removed vehicle was: its boxes over the past frames, a few pixels of antialiasing round
    from ablate.raster.render import ego_matrix

    m = ego_matrix(base.tracks[0, base.now], raster)
    P, L, W = CFG.past_frames, *base.result.dims[gone]
    past = base.tracks[gone, base.now - P + 1 : base.now + 1]
    px = box_corners(past[:, 0], past[:, 1], past[:, 2], L + 1.0, W + 1.0).reshape(-1, 2) @ m[:2, :2].T + m[:2, 2]
    rows, cols = np.nonzero((a != b).any(0))
    lo, hi = np.floor(px.min(0)) - 1, np.ceil(px.max(0)) + 1  # pixel centres against edges, antialiasing
    assert lo[0] <= cols.min() and cols.max() <= hi[0] and lo[1] <= rows.min() and rows.max() <= hi[1]


def test_a_drive_s_renderer_follows_it_and_renders_what_a_fresh_one_renders():
    """The static canvas is drawn once and followed while it covers the view at nearly its heading: identical
    to a fresh canvas while the heading holds, within 2 grey levels on average once it turns a little, and
    redrawn (follow says False) once the ego leaves it or turns further."""
    from ablate.drive.rollout import Drive
    from ablate.raster.config import RasterConfig
    from ablate.raster.render import FOLLOW_TURN_RAD, Renderer

    raster = RasterConfig()
    for kind in ("cruise", "curve"):
        d = Drive(build_spec(0, CFG, kind), CFG, HORIZON_S, 2)
        r, redrawn, diffs = Renderer(d.view(), raster, reach_m=20.0), 0, []
        yaw0 = float(d.view().ego_pose[2])
        while not d.done:
            d.act(None)
            view = d.view()
            turn = abs((float(view.ego_pose[2]) - r._canvas_yaw + np.pi) % (2 * np.pi) - np.pi)
            if not r.follow(view):
                r, redrawn = Renderer(view, raster, reach_m=20.0), redrawn + 1
            else:
                assert turn <= FOLLOW_TURN_RAD
            a = r.render(targets=False).inputs.astype(int)
            b = Renderer(view, raster).render(targets=False).inputs.astype(int)
            assert np.array_equal(a[4:], b[4:]), kind  # the dynamic channels are drawn per frame
            diffs.append((turn, np.abs(a[:4] - b[:4]).mean()))
        assert redrawn >= 1, kind  # 8 s at cruise speed leaves a canvas reaching 20 m
        assert all(m == 0 for t, m in diffs if t < 1e-9), kind
        assert max(m for _, m in diffs) < 2.0, kind  # of 255: resampled edges of lines
        if kind == "curve":
            assert abs(float(d.view().ego_pose[2]) - yaw0) > 2 * FOLLOW_TURN_RAD  # it turned: redraws were due to turning too


def test_the_tracked_expert_s_first_plan_is_the_expert_s_own_future():
    """`--policy tracked`: from the state a drive is in, the plan is where the expert drives from there."""
    sp = [build_spec(5, CFG, "parked_cars")]  # its first plan nudges 1 m to the side
    K = CFG.future_steps
    for spec, e in zip(sp, run(sp, CFG, Expert(), HORIZON_S)):
        d = Drive(spec, CFG, HORIZON_S)
        want = to_ego_frame(e.tracks[0, e.now], e.tracks[0, e.now + 1 : e.now + 1 + K])[:, :2]
        assert np.allclose(TrackedExpert().plan([d])[0], want, atol=1e-9), spec.kind
        assert d.step == d.now and np.array_equal(d.tracks[0, : d.now + 1], e.tracks[0, : e.now + 1])  # untouched


@pytest.mark.slow
def test_the_expert_s_plans_through_the_tracker_break_no_rule():
    """The expert's plans, re-planned from every state and followed by the tracker at the 1-s preview, drive one
    scene of every kind to its end without a collision or a rule broken: what a model breaks beyond this is the
    model's. (Progress is not asserted: at a stop sign the preview averages "stand one more step, then go" into a
    creep that never stands, docs/driving.md.)"""
    sp = specs()
    expert = run(sp, CFG, Expert(), HORIZON_S)
    for d, e in zip(run(sp, CFG, TrackedExpert(), HORIZON_S), expert):
        m = judge(d, e)
        assert d.end is None, (d.spec.kind, d.end)
        assert not any(m[k] for k in ("collision", "offroad", "red_light", "stop_sign", "crosswalk_yield")), (d.spec.kind, m)
