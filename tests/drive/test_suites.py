"""The stress suites (`ablate/drive/suites.py`) and the IDM reference (`ablate/drive/planner.py`): each suite's
scenes are its situation, the expert passes every one, and what a suite or a reference fails is what it should."""

import numpy as np
import pytest

from ablate.drive import suites
from ablate.drive.planner import IDMPlanner
from ablate.drive.rollout import ConstantVelocity, Expert, run
from ablate.drive.rules import judge
from ablate.world import WorldConfig
from ablate.world.scenarios import build_spec

WORLD = WorldConfig()
FIRST = 2_000_000
HORIZON_S = 8.0


def test_each_suite_builds_its_own_situation_the_same_every_time():
    for name, suite in suites.SUITES.items():
        specs = suites.specs(name, WORLD, FIRST, 4)
        assert [s.kind for s in specs] == [suite.kinds[i % len(suite.kinds)] for i in range(4)]
        assert suite.modes is None or {s.mode for s in specs} <= set(suite.modes)
        assert [s.seed for s in specs] == [s.seed for s in suites.specs(name, WORLD, FIRST, 4)]
        assert all(s.seed >= FIRST for s in specs) and len({s.seed for s in specs}) == 4
        if suite.perturbed:  # shifted towards the road's middle, turned either way, no other car on the road
            assert {s.perturb[0] for s in specs} == {WORLD.perturb.lateral_m}
            assert {np.sign(s.perturb[1]) for s in specs} == {-1.0, 1.0}
            assert not any(a.type == "vehicle" for s in specs for a in s.agents)
        else:
            assert all(s.perturb == (0.0, 0.0) for s in specs)


def test_a_situation_this_world_never_builds_is_one_clear_error():
    with pytest.raises(suites.SuiteError, match="suite slow_car: no lead_vehicle scene of mode no such mode in 50 seeds"):
        _never("slow_car")
    with pytest.raises(suites.SuiteError, match="unknown suite 'nudgee'"):
        suites.check(["nudgee"])


def _never(name):
    """A suite whose mode the builder never picks (patched out of the suite's modes)."""
    original = suites.SUITES[name]
    suites.SUITES[name] = suites.Suite(original.kinds, ("no such mode",), original.what)
    try:
        suites.specs(name, WORLD, FIRST, 1)
    finally:
        suites.SUITES[name] = original


def _rates(policy, name: str, n: int) -> tuple[list[bool], list]:
    specs = suites.specs(name, WORLD, FIRST, n)
    ref = run(specs, WORLD, Expert(), HORIZON_S)
    drives = ref if isinstance(policy, Expert) else run(specs, WORLD, policy, HORIZON_S)
    return [suites.passed(name, judge(d, r), d) for d, r in zip(drives, ref)], drives


@pytest.mark.slow  # 5 suites x 8 scenes x 8 s
@pytest.mark.parametrize("name", list(suites.SUITES))
def test_the_expert_passes_every_suite(name):
    ok, _ = _rates(Expert(), name, 8)
    assert all(ok), [i for i, x in enumerate(ok) if not x]


def test_recovering_means_back_at_the_lane_centre_and_constant_velocity_is_not():
    ok, drives = _rates(Expert(), "recover", 2)
    assert all(ok)
    _, d = drives[0].ego.path.project(drives[0].tracks[0, [drives[0].now, drives[0].step], :2])
    assert abs(d[0]) > 0.8 * WORLD.perturb.lateral_m and abs(d[1]) <= suites.RECOVERED_M  # started off, ended on
    cv, _ = _rates(ConstantVelocity(), "recover", 2)
    assert not any(cv)  # it keeps its heading error and leaves the lane


@pytest.mark.slow  # seconds: the fast tier stays under two minutes
def test_idm_follows_stops_for_red_and_at_stop_signs_but_does_not_yield_to_oncoming_turns():
    quiet = WorldConfig(distractor_vehicles=[0, 0], distractor_parked=[0, 0], distractor_pedestrians=[0, 0], mix_prob=0.0)

    def judged(kind, keep, n=4):
        specs = [s for s in (build_spec(seed, quiet, kind) for seed in range(60)) if keep(s)][:n]
        ref = run(specs, quiet, Expert(), HORIZON_S)
        return [judge(d, r) for d, r in zip(run(specs, quiet, IDMPlanner(), HORIZON_S), ref)]

    for m in judged("lead_vehicle", lambda s: s.mode in ("stopped", "braking")):
        assert m["collision"] == 0 and m["speeding"] == 0
    for m in judged("traffic_light", lambda s: s.mode == "red"):
        assert m["red_light"] == 0 and m["collision_at_fault"] == 0
    for m in judged("stop_sign", lambda s: True):
        assert m["stop_sign"] == 0
    turns = judged("unprotected_turn", lambda s: True, n=8)
    assert any(m["collision_at_fault"] for m in turns)  # it does not look at cross traffic: the baseline it is


def test_a_failed_drive_says_why_and_the_rates_count_each_reason():
    specs = suites.specs("recover", WORLD, FIRST, 2)
    ref = run(specs, WORLD, Expert(), HORIZON_S)
    cv = run(specs, WORLD, ConstantVelocity(), HORIZON_S)
    rows = [judge(d, r) for d, r in zip(cv, ref)]
    why = [suites.failures("recover", r, d) for r, d in zip(rows, cv)]
    assert all(why) and all(set(w) <= set(suites.reasons("recover")) for w in why)
    assert all(("offroad" in w) == bool(r["offroad"]) for w, r in zip(why, rows))
    rates = suites.pass_rates("recover", rows, cv)
    assert rates["closed_loop.suite.recover.pass"] == 0.0
    for reason in suites.reasons("recover"):
        assert rates[f"closed_loop.suite.recover.fail.{reason}"] == np.mean([reason in w for w in why])
    cell = suites.why_cell("recover", rates.get)
    assert cell.split(",")[0].split()[0] in why[0] + why[1]
    assert suites.why_cell("nudge", rates.get) == "–"  # nothing of nudge logged
    assert suites.failures("recover", judge(ref[0], ref[0]), ref[0]) == []  # the expert: nothing to say
