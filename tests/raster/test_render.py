"""Channels, geometry (a box lands where it should, heading up), fast path vs the naive baseline."""

import cv2
import numpy as np
import pytest

from ablate.raster import CHANNELS, TARGETS, RasterConfig, Renderer, channel_indices, ego_matrix
from ablate.raster.render import render
from ablate.world import episode, generate


def test_channel_names_and_groups():
    assert len(CHANNELS) == 17
    assert CHANNELS[:7] == ("roadmap_lanes", "roadmap_stops", "roadmap_crosswalks", "speed_limit", "route", "ego_past", "ego_box")
    assert CHANNELS[7:12] == tuple(f"lights_t{k}" for k in (-4, -3, -2, -1)) + ("lights_t0",)
    assert CHANNELS[12:] == tuple(f"objects_t{k}" for k in (-4, -3, -2, -1)) + ("objects_t0",)
    assert len(TARGETS) == 22 and TARGETS[:2] == ("drivable", "cause")
    r = RasterConfig()
    assert r.indices("dense") == list(range(7))
    assert r.indices("objects") == list(range(12, 17))
    assert channel_indices(["lights_t0", "route"]) == [4, 11]
    with pytest.raises(ValueError, match="unknown channel 'lidar'; valid: families"):
        channel_indices(["lidar"])
    with pytest.raises(ValueError, match="raster.groups.dense: unknown channel"):
        RasterConfig(groups={"dense": ["roadmap", "radar"]})


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.2, np.pi])
def test_world_points_land_on_the_right_pixels_heading_up(yaw):
    cfg = RasterConfig(size_px=100, m_per_px=0.5, ego_ahead_frac=0.8)
    pose = np.array([12.0, -7.0, yaw])
    m = ego_matrix(pose, cfg)
    fwd, left = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])

    def px(p):
        return m[:2, :2] @ p + m[:2, 2]

    cx, cy = 50 - 0.5, 80 - 0.5  # pixel-centre coordinates of the ego
    assert np.allclose(px(pose[:2]), [cx, cy])
    assert np.allclose(px(pose[:2] + 10 * fwd), [cx, cy - 20])  # ahead is up
    assert np.allclose(px(pose[:2] + 5 * left), [cx - 10, cy])  # left is left


def test_a_box_in_the_scene_is_drawn_at_its_world_position(world, raster):
    sc = generate(2, world, "parked_cars")
    out = render(sc, raster)
    m = ego_matrix(sc.ego_pose, raster)
    k = next(i for i, t in enumerate(sc.agent_types) if t == "parked")
    x, y, yaw, _ = sc.sim.tracks[k + 1, sc.index]
    want = m[:2, :2] @ [x, y] + m[:2, 2]
    lab = cv2.connectedComponentsWithStats((out.inputs[CHANNELS.index("objects_t0")] > 127).astype(np.uint8))
    centroids = lab[3][1:]
    assert np.min(np.linalg.norm(centroids - want, axis=1)) < 0.5
    ego = np.argwhere(out.inputs[CHANNELS.index("ego_box")] > 127).mean(0)
    assert np.allclose(ego, [raster.size_px * raster.ego_ahead_frac - 0.5, raster.size_px / 2 - 0.5], atol=0.5)
    rows, cols = np.nonzero(out.inputs[CHANNELS.index("ego_box")] > 127)
    assert np.ptp(rows) > np.ptp(cols)  # the ego's long side points up


def test_outputs_are_uint8_with_the_configured_size(world):
    cfg = RasterConfig(size_px=400, m_per_px=0.2)
    out = render(generate(1, world), cfg)
    assert out.inputs.dtype == np.uint8 and out.inputs.shape == (17, 400, 400)
    assert out.targets.dtype == np.uint8 and out.targets.shape == (22, 400, 400)
    assert out.ego_future.shape == (10, 4) and out.ego_past.shape == (5, 4)
    assert np.allclose(out.ego_past[-1], [0.0, 0.0, 0.0, out.ego_past[-1, 3]])


def test_cause_mask_covers_the_cause(world, raster):
    sc = next(s for s in (generate(i, world, "lead_vehicle") for i in range(50)) if s.causes[0].kind == "vehicle")
    out = render(sc, raster)
    cause = out.targets[TARGETS.index("cause")] > 127
    objects = out.inputs[CHANNELS.index("objects_t0")] > 127
    assert cause.any() and (cause & objects).sum() >= 0.8 * cause.sum()


def _moments(img, border=4):
    """Ink and centre of mass away from the border (cv2 clips lines at an image edge a little differently)."""
    w = img.astype(np.float64)[border:-border, border:-border]
    mass = w.sum()
    rows, cols = np.indices(w.shape)
    return mass, (np.array([(w * rows).sum(), (w * cols).sum()]) / mass if mass else np.zeros(2))


def test_fast_path_matches_the_naive_baseline(world, raster):
    """Warping the canvas resamples thin lines (bilinear), so compare what survives resampling exactly:
    each channel's ink and its centre of mass. A misplaced layer moves the centre; a lost one, the ink."""
    for seed in range(12):
        sc = generate(seed, world)
        fast, naive = render(sc, raster), Renderer(sc, raster, naive=True).render()
        for a, b in ((fast.inputs, naive.inputs), (fast.targets, naive.targets)):
            for c in range(len(a)):
                (ma, ca), (mb, cb) = _moments(a[c]), _moments(b[c])
                # cv2's anti-aliasing of 1-px features (stop lines) depends on their sub-pixel phase
                assert abs(ma - mb) <= 0.35 * max(ma, mb) + 255, (seed, c, ma, mb)
                assert np.abs(ca - cb).max() < 1.5, (seed, c, ca, cb)
        assert np.array_equal(fast.ego_future, naive.ego_future)


def _polygon_centroid(p):
    x, y = p[:, 0], p[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = cross.sum() / 2
    return np.array([((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]) / (6 * area)


@pytest.mark.parametrize("naive", [False, True])
def test_static_layers_land_where_the_map_says(world, naive):
    """A crosswalk (a large polygon) through the canvas warp and through direct drawing alike."""
    cfg = RasterConfig(size_px=160, m_per_px=0.3)
    checked = 0
    for seed in range(40):
        sc = generate(seed, world, "crosswalk")
        out = Renderer(sc, cfg, naive=naive).render()
        m = ego_matrix(sc.ego_pose, cfg)
        poly = sc.map.crosswalks[0].polygon @ m[:2, :2].T + m[:2, 2]
        if poly.min() < 2 or poly.max() > cfg.size_px - 3:
            continue  # not wholly in view
        img = out.inputs[CHANNELS.index("roadmap_crosswalks")].astype(np.float64)
        rows, cols = np.indices(img.shape)
        got = np.array([(img * cols).sum(), (img * rows).sum()]) / img.sum()
        err = np.abs(got - _polygon_centroid(poly))
        # cv2's anti-aliased fill is sub-pixel across a scanline and rounds to whole scanlines down the image
        assert err[0] < 0.3 and err[1] < 0.55, (seed, got, _polygon_centroid(poly))
        checked += 1
    assert checked >= 5


def test_episode_canvas_gives_the_same_frames_as_single_renders(world, raster):
    ep = episode(6, world, 4.0, "curve")
    r = Renderer(ep, raster, frames=ep.frames)
    for f in list(ep.frames)[::5]:
        a = r.render(f).inputs
        b = render(ep.at(f), raster).inputs
        assert np.abs(a.astype(int) - b.astype(int)).mean() < 1.0


def test_the_view_must_hold_the_horizon():
    with pytest.raises(ValueError, match="cannot hold the 2.0 s horizon"):
        RasterConfig(size_px=32, m_per_px=0.5).check_horizon(15.0, 2.0)
    for bad in ({"size_px": 0}, {"size_px": -3}, {"m_per_px": 0.0}, {"ego_ahead_frac": 1.2}):
        with pytest.raises(ValueError, match="raster."):
            RasterConfig(**bad)


def test_overlapping_polygons_fill_as_a_union():
    from ablate.raster.render import SCALE, _fill

    a = np.array([[2, 2], [12, 2], [12, 12], [2, 12]]) * SCALE
    img = np.zeros((20, 20), np.uint8)
    _fill(img, [a.astype(np.int32), (a + 4 * SCALE).astype(np.int32)], 255)
    assert img[8, 8] == 255 and img[4, 4] == 255 and img[14, 14] == 255
