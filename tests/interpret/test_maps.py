"""Attention pictures: upsampling puts a cell's weight on its own input pixels; JSD and overlays behave."""

import numpy as np
import pytest
import torch

from ablate.interpret import maps
from ablate.models.grid import Grid


@pytest.mark.parametrize("stride", [2, 4, 8])
@pytest.mark.parametrize("cell", [(0, 0), (3, 5), (11, 2)])
def test_a_peak_at_a_feature_cell_lands_on_its_input_pixels(stride, cell):
    h = 12
    alpha = np.full((h, h), 1e-4, np.float32)
    alpha[cell] = 1.0
    alpha /= alpha.sum()
    up = maps.upsample(alpha, stride)
    assert up.shape == (h * stride, h * stride)
    assert np.isclose(up.sum(), 1.0, rtol=1e-4)
    r, c = np.unravel_index(up.argmax(), up.shape)
    assert cell[0] * stride <= r < (cell[0] + 1) * stride and cell[1] * stride <= c < (cell[1] + 1) * stride
    block = up[cell[0] * stride : (cell[0] + 1) * stride, cell[1] * stride : (cell[1] + 1) * stride]
    assert block.sum() > 0.25  # the block holds the largest share, not a neighbour
    # the same pixels are the ones the model's grid maps back to that cell
    grid = Grid(h * stride, 0.5, 0.75, stride)
    n = h * stride
    x = (n * 0.75 - (r + 0.5)) * 0.5  # pixel centre -> ego metres
    y = (n / 2 - (c + 0.5)) * 0.5
    idx, _ = grid.to_cells(torch.tensor([[x, y]], dtype=torch.float64))
    assert int(idx[0]) == cell[0] * h + cell[1]


def test_jsd_is_zero_for_the_same_map_one_for_disjoint_and_symmetric():
    rng = np.random.default_rng(0)
    p, q = rng.random((6, 6)), rng.random((6, 6))
    assert maps.jsd(p, p) == pytest.approx(0.0, abs=1e-12)
    a, b = np.zeros((4, 4)), np.zeros((4, 4))
    a[0, 0], b[3, 3] = 1.0, 1.0
    assert maps.jsd(a, b) == pytest.approx(1.0)
    assert maps.jsd(p, q) == pytest.approx(maps.jsd(q, p)) and 0 < maps.jsd(p, q) < 1


def test_mass_threshold_keeps_the_requested_share():
    m = np.array([0.5, 0.3, 0.15, 0.05])
    assert maps.mass_threshold(m, 0.5) == 0.5
    assert maps.mass_threshold(m, 0.8) == 0.3
    assert (m >= maps.mass_threshold(m, 0.9)).sum() == 3


def test_overlay_colours_where_attention_is_and_outlines_the_cause():
    n, stride = 64, 4
    rgb = np.zeros((n, n, 3))
    alpha = np.full((n // stride, n // stride), 1e-6)
    alpha[2, 12] = 1.0
    cause = np.zeros((n, n), bool)
    cause[40:50, 10:20] = True
    img = maps.overlay(rgb, alpha / alpha.sum(), stride, cause, tile_px=128)
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    s = 128 / n
    hot = img[int(2 * stride * s) : int(3 * stride * s), int(12 * stride * s) : int(13 * stride * s)]
    cold = img[100:120, 100:120]
    assert hot.mean() > cold.mean() + 50
    edge = img[int(40 * s), int(15 * s)]  # the cause's top edge: cyan
    assert edge[1] > 100 and edge[2] > 100 and edge[0] < 100


def test_grid_and_label_shape_tiles():
    tiles = [np.zeros((10, 20, 3), np.uint8)] * 5
    g = maps.grid(tiles, 2, pad=2)
    assert g.shape == (3 * 12 + 2, 2 * 22 + 2, 3)
    assert maps.label(tiles[0], ["a", "b"]).shape[0] == 10 + 2 * 14 + 4
    with pytest.raises(ValueError, match="no tiles"):
        maps.grid([], 3)
