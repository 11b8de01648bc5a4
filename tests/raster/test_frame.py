"""The one ego-frame <-> pixel mapping, and that the renderer, the model's grid, the metrics and the overlays use it."""

import numpy as np
import pytest
import torch

from ablate import metrics
from ablate.models.grid import Grid
from ablate.raster import RasterConfig, ego_matrix
from ablate.raster.frame import ego_px, to_metres, to_px

SIZE, MPP, AHEAD = 96, 0.5, 0.8


def test_the_ego_sits_at_its_pixel_and_the_axes_point_up_and_left():
    assert ego_px(SIZE, AHEAD) == pytest.approx((48.0, 76.8))
    assert to_px(0.0, 0.0, SIZE, MPP, AHEAD) == pytest.approx((48.0, 76.8))
    assert to_px(1.0, 0.0, SIZE, MPP, AHEAD) == pytest.approx((48.0, 74.8))  # 1 m ahead: 2 rows up
    assert to_px(0.0, 1.0, SIZE, MPP, AHEAD) == pytest.approx((46.0, 76.8))  # 1 m left: 2 columns left


@pytest.mark.parametrize("kind", [np.asarray, torch.as_tensor])
def test_round_trip_for_arrays_and_tensors(kind):
    x, y = kind([0.3, -7.1, 30.0]), kind([2.2, -11.9, 0.0])
    back = to_metres(*to_px(x, y, SIZE, MPP, AHEAD), SIZE, MPP, AHEAD)
    assert np.allclose(np.asarray(back[0]), np.asarray(x)) and np.allclose(np.asarray(back[1]), np.asarray(y))


def test_the_renderer_grid_and_metrics_agree_with_it():
    cfg = RasterConfig(size_px=SIZE, m_per_px=MPP, ego_ahead_frac=AHEAD)
    pt = np.array([12.5, -3.0])  # ego frame; the ego at the world origin heading along world x
    col, row = to_px(pt[0], pt[1], SIZE, MPP, AHEAD)
    m = ego_matrix(np.zeros(3), cfg)
    assert np.allclose((m @ np.array([pt[0], pt[1], 1.0]))[:2], [col - 0.5, row - 0.5])  # OpenCV's centres
    g = Grid(SIZE, MPP, AHEAD, stride=4)
    gc, gr = g.to_grid(torch.tensor(pt))
    assert float(gc) == pytest.approx(col / 4) and float(gr) == pytest.approx(row / 4)
    # a 1 x 1 m box (2 x 2 px) at the point covers the pixels whose centres i + 0.5 lie within a pixel of it
    mask = metrics.box_masks(torch.tensor([[pt]]), torch.zeros(1, 1), 1.0, 1.0, SIZE, MPP, AHEAD)[0, 0]
    rows, cols = torch.nonzero(mask, as_tuple=True)
    near = lambda c: {i for i in range(SIZE) if abs(i + 0.5 - c) <= 1.0 + 1e-9}
    assert set(rows.tolist()) == near(row) == {51, 52} and set(cols.tolist()) == near(col) == {53, 54}
