"""Log replay: the logged agents follow their logs whatever the ego does, the log's own drive is the log, and the
rules judge a logged drive where the log can tell (what it cannot is NaN)."""

import math

import numpy as np
import pytest

from ablate.drive.replay import LogDrive, judge_log, replay
from ablate.drive.rollout import ConstantVelocity, Expert
from ablate.womd.convert import to_scene
from ablate.world import WorldConfig
from helpers.womd import scenario

WORLD = WorldConfig()
H = 8.0  # s: WOMD's logged future


class Speed:
    """Plans a straight line at a fixed speed (a policy that stops: 0)."""

    def __init__(self, v: float) -> None:
        self.name, self.v = f"speed{v:g}", v

    def plan(self, drives):
        K = WORLD.future_steps
        return [np.stack([self.v * WORLD.dt_s * np.arange(1, K + 1), np.zeros(K)], 1) for _ in drives]


def _log(speed=8.0):
    return to_scene(scenario(0, speed_mps=speed), WORLD, future_s=H)


def test_the_log_s_own_drive_is_the_log_and_its_red_light_is_caught():
    sc = _log()
    d = replay([sc], WORLD, Expert(), H)[0]
    T = len(d.times)
    assert d.end is None and d.step == T - 1 and np.array_equal(d.tracks, sc.sim.tracks[:, :T])
    r = judge_log(d, d)
    # the synthetic ego keeps 8 m/s through the signal at x = 29 m, red from 3 s: the log ran the light
    assert r["red_light"] == 1.0 and r["collision"] == 0.0 and r["offroad"] == 0.0 and r["progress"] == 1.0
    assert math.isnan(r["crosswalk_yield"]) and math.isnan(r["stuck"]) and r["score"] == 0.0


def test_the_other_agents_ignore_the_ego_and_a_policy_that_runs_into_them_is_at_fault():
    sc = _log()
    ref = replay([sc], WORLD, Expert(), H)[0]
    stop, fast = (replay([sc], WORLD, Speed(v), H)[0] for v in (0.0, 14.0))
    for d in (stop, fast):
        end = d.step + 1
        assert np.array_equal(d.tracks[1:, :end], sc.sim.tracks[1:, :end])  # non-reactive: their logs, whatever
        assert np.array_equal(d.tracks[0, : d.now + 1], sc.sim.tracks[0, : d.now + 1])  # the past is the log's
    s = judge_log(stop, ref)
    assert s["red_light"] == 0.0 and s["collision"] == 0.0 and 0.0 < s["progress"] < 0.3
    f = judge_log(fast, ref)
    assert fast.end == "collision" and f["collision_at_fault"] == 1.0 and f["score"] == 0.0  # into the lead car


def test_constant_velocity_on_a_straight_log_drives_the_log():
    sc = _log(speed=2.0)  # 2 m/s: the ego never reaches the signal, and stays behind the pedestrian
    ref = replay([sc], WORLD, Expert(), H)[0]
    cv = replay([sc], WORLD, ConstantVelocity(), H)[0]
    assert np.abs(cv.tracks[0] - ref.tracks[0]).max() < 0.05
    r = judge_log(cv, ref)
    assert r["red_light"] == 0.0 and r["collision"] == 0.0 and r["progress"] == pytest.approx(1.0, abs=0.01)


def test_a_drive_longer_than_its_log_is_refused_in_one_line():
    sc = to_scene(scenario(0), WORLD)  # the sample's 2 s of future only
    with pytest.raises(ValueError, match="convert it with future_s >= 8"):
        LogDrive(sc, WORLD, H)
