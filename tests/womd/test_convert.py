"""A WOMD Scenario as one of our scenes: resampled to world.dt_s, the SDC as the ego with its logged future, the
map's features in the world's own channels, invalid frames drawn nowhere, causes unknown, every loss counted."""

import numpy as np
import pytest

from ablate.raster import RasterConfig
from ablate.raster.channels import channel_names
from ablate.raster.render import Renderer
from ablate.womd.convert import Counts, to_scene
from ablate.world import WorldConfig
from ablate.world.map import LIGHT_STATES
from helpers.womd import CURRENT, scenario

WORLD = WorldConfig()


def _render(s):
    counts = Counts()
    sc = to_scene(s, WORLD, counts)
    r = Renderer(sc, RasterConfig()).render()
    return sc, dict(zip(channel_names(WORLD.past_frames), r.inputs)), r, counts


def test_the_scenario_becomes_a_scene_at_our_frames_with_the_sdc_as_the_ego():
    sc, _, r, _ = _render(scenario(3, speed_mps=8.0))
    P, K, dt = WORLD.past_frames, WORLD.future_steps, WORLD.dt_s
    assert sc.sim.tracks.shape[1] == P + K and sc.index == P - 1 and np.allclose(np.diff(sc.sim.times), dt)
    assert sc.kind == "real" and sc.spec.ego.route == [1]  # the lane it drives along
    assert np.allclose(r.ego_future[:, 0], 8.0 * dt * np.arange(1, K + 1), atol=1e-6)  # the logged future, resampled
    assert np.allclose(sc.ego_pose[:2], 0.0, atol=1e-6) and sc.ego_dims.tolist() == pytest.approx([4.8, 2.0])
    assert sc.map.lanes[2].speed_limit_mps == pytest.approx(35 * 0.44704)


def test_every_drawn_feature_lands_in_its_channel_and_the_signal_is_read_per_frame():
    sc, ch, _, counts = _render(scenario(0))
    for name in ("roadmap_lanes", "roadmap_stops", "roadmap_crosswalks", "speed_limit", "route", "ego_past", "ego_box"):
        assert ch[name].any(), name
    green = sc.sim.light_states[0]
    assert green[: sc.index + 1].tolist() == [LIGHT_STATES.index("green")] * (sc.index + 1)
    assert green[-1] == LIGHT_STATES.index("yellow")  # 3 s after the log's start: CAUTION
    assert ch["lights_t0"].any()
    assert {"speed_bumps dropped (no channel for them): 1", "driveways dropped (no channel for them): 1"} <= set(counts.lines())


def test_invalid_frames_and_a_late_agent_are_drawn_nowhere_and_counted():
    """The pedestrian's WOMD step 10 (the current one) is invalid: its box is in the frame before and not in the
    current one. The car that enters at step 30 (2 s after the current step) is in no input frame."""
    sc, ch, _, counts = _render(scenario(0))
    ped = list(sc.sim.types).index("pedestrian")
    assert np.abs(sc.sim.tracks[ped, sc.index, :2]).min() > 1e5 and np.abs(sc.sim.tracks[ped, sc.index - 1, :2]).max() < 100
    late = int(np.nonzero(sc.sim.ids == 401)[0][0])
    assert (np.abs(sc.sim.tracks[late, : sc.index + 1, :2]) > 1e5).all()
    objs = [ch[f"objects_t{k}" if k else "objects_t0"] for k in (-1, 0)]
    assert objs[0].sum() > objs[1].sum()  # the pedestrian is drawn in the frame before only
    assert "agents invalid at some frame (missing steps, appearing late, leaving early): 2" in counts.lines()


def test_causes_are_unknown_in_a_log_never_made_up():
    sc, _, r, _ = _render(scenario(0))
    assert not sc.causes_known and sc.causes == [] and not r.targets[1].any()


def test_scenarios_that_cannot_be_scenes_are_counted_not_crashed_on():
    counts = Counts()
    bad_ego = scenario(0)
    bad_ego.tracks[0].states[CURRENT].valid = False
    short = scenario(1)
    del short.timestamps_seconds[CURRENT + 5 :]
    alone = scenario(2)
    alone.sdc_track_index = 99
    assert [to_scene(s, WORLD, counts) for s in (bad_ego, short, alone)] == [None, None, None]
    assert counts.n == {"ego track invalid at the current step or within the frames": 1,
                        "scenario shorter than past_frames and the future asked for at world.dt_s": 1,
                        "scenario without a current step or an ego track": 1}
    lost = scenario(3)
    del lost.map_features[:]  # no lane at all: the ego's own track is its route
    c = Counts()
    sc = to_scene(lost, WORLD, c)
    assert sc is not None and c.n["scenarios whose ego follows no lane: the logged track is the route"] == 1
    Renderer(sc, RasterConfig()).render()  # and it renders
