"""Determinism, counterfactuals, episodes and bad input of the world."""

import hashlib
import subprocess
import sys

import numpy as np
import pytest

from ablate.raster.render import render
from ablate.world import KINDS, WorldConfig, episode, generate

DIGEST = """
import hashlib, sys
from ablate.raster import RasterConfig
from ablate.raster.render import render
from ablate.world import generate, WorldConfig
r = render(generate(int(sys.argv[1]), WorldConfig()), RasterConfig())
print(hashlib.sha256(r.inputs.tobytes() + r.targets.tobytes() + r.ego_future.tobytes()).hexdigest())
"""


def _digest(seed, world, raster):
    r = render(generate(seed, world), raster)
    return hashlib.sha256(r.inputs.tobytes() + r.targets.tobytes() + r.ego_future.tobytes()).hexdigest()


def test_same_seed_same_bytes_also_across_processes(world, raster):
    here = [_digest(s, world, raster) for s in (3, 11)]
    assert here == [_digest(s, world, raster) for s in (3, 11)]
    there = [subprocess.run([sys.executable, "-c", DIGEST, str(s)], capture_output=True, text=True, check=True).stdout.strip()
             for s in (3, 11)]
    assert here == there


def test_different_seeds_differ(world, raster):
    digests = {_digest(s, world, raster) for s in range(12)}
    assert len(digests) == 12


@pytest.mark.slow
def test_every_kind_is_varied_by_its_seed(world):
    for kind in KINDS:
        modes = {generate(s, world, kind).mode for s in range(30)}
        speeds = {round(float(generate(s, world, kind).ego_pose[3]), 1) for s in range(8)}
        assert len(speeds) > 3, kind
        if kind in ("curve", "lead_vehicle", "traffic_light", "crosswalk", "stop_sign"):
            assert len(modes) > 1, (kind, modes)


def _find(kind, world, pred):
    for s in range(200):
        sc = generate(s, world, kind)
        if pred(sc):
            return sc
    raise AssertionError(f"no {kind} scene matched")


def _travel(sc):
    return float(np.linalg.norm(sc.ego_future[-1, :2] - sc.ego_pose[:2]))


def test_red_to_green_and_the_expert_no_longer_stops(world):
    sc = _find("traffic_light", world, lambda s: s.mode == "red" and any(c.kind == "traffic_light" for c in s.causes)
               and s.ego_future[:, 3].min() < s.ego_pose[3] - 0.5)
    cf = sc.counterfactual(light="green")
    assert not any(c.kind == "traffic_light" for c in cf.causes)
    assert _travel(cf) > _travel(sc) + 1.0
    assert cf.ego_future[:, 3].min() > sc.ego_future[:, 3].min()
    back = cf.counterfactual(light="red")
    assert any(c.kind == "traffic_light" for c in back.causes) or _travel(back) < _travel(cf)


def test_removing_the_lead_car_speeds_the_plan_up(world):
    sc = _find("lead_vehicle", world, lambda s: s.mode in ("stopped", "braking") and any(c.kind == "vehicle" for c in s.causes))
    lead = next(c.object_id for c in sc.causes if c.kind == "vehicle")
    cf = sc.counterfactual(remove=[lead])
    assert lead not in cf.agent_ids
    assert not any(c.object_id == lead for c in cf.causes)
    assert _travel(cf) > _travel(sc) + 1.0
    assert [c.kind for c in sc.counterfactual(remove=["vehicles"]).causes] == ["road"]


def test_removing_pedestrians_clears_the_crosswalk(world):
    sc = _find("crosswalk", world, lambda s: any(c.kind == "pedestrian" for c in s.causes))
    cf = sc.counterfactual(remove=["pedestrians"])
    assert not any(c.kind == "pedestrian" for c in cf.causes)
    assert "pedestrian" not in cf.agent_types
    assert _travel(cf) >= _travel(sc)


def test_counterfactual_leaves_the_original_untouched(world):
    import copy

    sc = generate(5, world, "traffic_light")
    before = copy.deepcopy((sc.sim.tracks, sc.spec.agents, sc.map.lights))  # deep: an in-place change shows
    cf = sc.counterfactual(remove=["vehicles", "pedestrians"], light="green")
    assert np.array_equal(sc.sim.tracks, before[0])
    assert repr(sc.spec.agents) == repr(before[1]) and repr(sc.map.lights) == repr(before[2])
    assert repr(cf.map.lights) != repr(before[2]) or len(cf.spec.agents) < len(before[1])  # the copy did change


def test_counterfactual_bad_requests(world):
    sc = generate(5, world, "traffic_light")
    with pytest.raises(ValueError, match="give object ids or one of"):
        sc.counterfactual(remove=["trees"])
    with pytest.raises(ValueError, match="no object with id"):
        sc.counterfactual(remove=[9999])
    with pytest.raises(ValueError, match="'green' or 'red'"):
        sc.counterfactual(light="blue")


def test_episode_frames_are_consecutive(world):
    ep = episode(4, world, 6.0, "traffic_light")
    frames = list(ep.frames)
    assert len(frames) == int(round(6.0 / world.dt_s)) + 1
    for a, b in zip(frames, frames[1:]):
        sa, sb = ep.at(a), ep.at(b)
        assert sb.time_s == pytest.approx(sa.time_s + world.dt_s)
        assert np.allclose(sb.ego_pose, sa.ego_future[0])
        assert np.allclose(sb.ego_past[-2], sa.ego_pose)
    first = ep.at(frames[0])
    same = generate(4, world, "traffic_light")
    assert np.allclose(first.ego_past, same.ego_past) and np.allclose(first.ego_future, same.ego_future)
    with pytest.raises(ValueError, match="no full past and future"):
        ep.at(frames[-1] + 1)


def test_bad_world_input_is_one_clear_line(world):
    with pytest.raises(ValueError, match=r"unknown scenario kind 'roundabout'; valid kinds: cruise, curve"):
        generate(0, world, "roundabout")
    with pytest.raises(ValueError, match="unknown scenario kind 'foo'"):
        WorldConfig(kinds=["cruise", "foo"])
    with pytest.raises(ValueError, match="world.dt_s must be positive"):
        WorldConfig(dt_s=0.0)
    with pytest.raises(ValueError, match=r"world.speed_limit_mps must be \[min, max\]"):
        WorldConfig(speed_limit_mps=[10.0, 5.0])
    with pytest.raises(ValueError, match="episode duration must lie in"):
        episode(0, world, 60.0)


def test_a_longer_past_with_the_warm_up_shortened_by_as_much_keeps_every_scene():
    """conf/recipe/past_8.yaml: eight past frames and a warm-up 0.6 s shorter start the simulation where five frames
    did, so each seed's scene is the same (its future, and the past both see), and a lever's rows pair on the same
    validation scenes; with the warm-up left as it was the scenes change."""
    import dataclasses

    from omegaconf import OmegaConf

    from ablate.config import CONF_DIR

    lever = OmegaConf.load(CONF_DIR / "recipe" / "past_8.yaml").world
    base = WorldConfig()
    longer = dataclasses.replace(base, past_frames=lever.past_frames, warmup_s=lever.warmup_s)
    moved = 0
    for seed in range(1_000_000, 1_000_012):
        a, b = generate(seed, base), generate(seed, longer)
        assert b.ego_past.shape[0] == 8 and np.array_equal(a.ego_future, b.ego_future), seed
        assert np.array_equal(a.ego_past, b.ego_past[-base.past_frames:]), seed
        c = generate(seed, dataclasses.replace(base, past_frames=lever.past_frames))
        moved += not np.array_equal(a.ego_future, c.ego_future)
    assert moved > 0
