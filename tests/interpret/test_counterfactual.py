"""Counterfactual pairs: the world re-simulates a scene with its cause removed or changed, keeping the history
as it happened, so the two rasters differ only in the changed element."""

import numpy as np
import pytest

from ablate.raster import CHANNELS, RasterConfig, Renderer
from ablate.world import generate

OBJECTS = [i for i, n in enumerate(CHANNELS) if n.startswith("objects_")]
LIGHTS = [i for i, n in enumerate(CHANNELS) if n.startswith("lights_")]


def _find(kind, world, want, tries=80):
    for seed in range(tries):
        sc = generate(1000 + seed, world, kind)
        if want(sc):
            return sc
    pytest.fail(f"no {kind} scene in {tries} seeds")


def _box_pixels(sc, raster, agent_id):
    """Every pixel the agent's box covers over the past frames (dilated by the anti-aliasing)."""
    import cv2

    from ablate.raster import ego_matrix
    from ablate.world.geometry import box_corners

    k = int(np.nonzero(sc.sim.ids == agent_id)[0][0])
    m = ego_matrix(sc.ego_pose, raster)
    mask = np.zeros((raster.size_px, raster.size_px), np.uint8)
    for x, y, yaw, _ in sc.sim.tracks[k, sc.index - sc.cfg.past_frames + 1 : sc.index + 1]:
        p = box_corners(x, y, yaw, *sc.sim.dims[k]) @ m[:2, :2].T + m[:2, 2]
        cv2.fillPoly(mask, [np.round(p).astype(np.int32)], 1)
    return cv2.dilate(mask, np.ones((5, 5), np.uint8)).astype(bool)


def test_removing_the_lead_vehicle_changes_only_its_pixels(world):
    raster = RasterConfig()
    sc = _find("lead_vehicle", world, lambda s: any(c.kind == "vehicle" for c in s.causes))
    lead = next(c.object_id for c in sc.causes if c.kind == "vehicle")
    cf = sc.counterfactual(remove=[lead])
    past = slice(sc.index - world.past_frames + 1, sc.index + 1)
    assert np.array_equal(cf.sim.tracks[0, past], sc.sim.tracks[0, past])  # the ego's history as it happened
    for k, oid in enumerate(cf.sim.ids[1:], 1):
        j = int(np.nonzero(sc.sim.ids == oid)[0][0])
        assert np.array_equal(cf.sim.tracks[k, past], sc.sim.tracks[j, past])
    a, b = Renderer(sc, raster).render().inputs, Renderer(cf, raster).render().inputs
    diff = a != b
    assert diff.any(), "removing the lead vehicle changed nothing"
    others = [i for i in range(len(CHANNELS)) if i not in OBJECTS]
    assert not diff[others].any(), [CHANNELS[i] for i in others if diff[i].any()]
    assert not (diff[OBJECTS] & ~_box_pixels(sc, raster, lead)).any()
    assert not any(c.object_id == lead and c.kind == "vehicle" for c in cf.causes)


def test_a_red_light_turned_green_changes_only_the_light_channels(world):
    raster = RasterConfig()
    sc = _find("traffic_light", world, lambda s: any(c.kind == "traffic_light" for c in s.causes))
    cf = sc.counterfactual(light="green")
    a, b = Renderer(sc, raster).render().inputs, Renderer(cf, raster).render().inputs
    diff = (a != b).reshape(len(CHANNELS), -1).any(1)
    assert diff[LIGHTS].any() and not np.delete(diff, LIGHTS).any(), [CHANNELS[i] for i in np.nonzero(diff)[0]]
    assert not any(c.kind == "traffic_light" for c in cf.causes)


def test_the_whole_drive_can_still_be_resimulated(world):
    sc = _find("lead_vehicle", world, lambda s: any(c.kind == "vehicle" for c in s.causes))
    lead = next(c.object_id for c in sc.causes if c.kind == "vehicle")
    kept, fresh = sc.counterfactual(remove=[lead]), sc.counterfactual(remove=[lead], keep_past=False)
    assert np.array_equal(kept.sim.tracks[0, : sc.index + 1], sc.sim.tracks[0, : sc.index + 1])
    assert not np.array_equal(fresh.sim.tracks[0, : sc.index + 1], sc.sim.tracks[0, : sc.index + 1])
