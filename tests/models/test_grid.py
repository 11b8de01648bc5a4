"""The ego frame <-> feature-grid mapping (cells of 2 m: stride 4 at 0.5 m/px), and the registries' names."""

import pytest
import torch

from ablate.models.grid import Grid, around
from ablate.nn.registry import Registry

GRID = Grid(size_px=96, m_per_px=0.5, ego_ahead_frac=0.8, stride=4)  # 24 x 24 cells; the ego at row 19.2


def test_round_trip_inside_the_view():
    xy = torch.tensor([[0.3, 0.0], [10.1, -3.7], [-5.0, 12.2], [37.9, 23.9]], dtype=torch.float64)
    cell, off = GRID.to_cells(xy)
    assert (off.abs() <= 0.5).all()
    assert torch.allclose(GRID.to_metres(cell, off), xy)


def test_a_point_outside_the_view_clamps_to_the_nearest_border_cell():
    # 100 m ahead (the view reaches 38.4 m), 100 m to the right, 100 m behind and left: no index out of range
    xy = torch.tensor([[100.0, 0.0], [0.0, -100.0], [-100.0, 100.0]], dtype=torch.float64)
    cell, off = GRID.to_cells(xy)
    rows, cols = (cell // GRID.w).tolist(), (cell % GRID.w).tolist()
    assert rows[0] == 0 and cols[1] == GRID.w - 1 and rows[2] == GRID.h - 1 and cols[2] == 0
    assert (off.abs() <= 0.5).all()  # the offset stops at the cell's edge: the decoded point is on the border
    back = GRID.to_metres(cell, off)
    assert back[0, 0] == pytest.approx(GRID.size_px * GRID.ego_ahead_frac * GRID.m_per_px)  # the view's top edge, 38.4 m
    assert back[1, 1] == pytest.approx(-GRID.size_px / 2 * GRID.m_per_px)  # its right edge, -24 m


def test_the_cells_around_a_point_point_at_it():
    # a waypoint straddling a row edge (offset -0.49 rows) and a point in the view's corner cell
    xy = torch.tensor([[10.02, 0.3], [38.3, 23.9]], dtype=torch.float64)
    cell, off = GRID.to_cells(xy)
    rel, mask = around(cell, off, 1, GRID.h, GRID.w)
    assert rel.shape == (2, 2, GRID.h, GRID.w) and mask.shape == (2, GRID.h, GRID.w)
    assert mask[0].sum() == 9 and mask[1].sum() == 4  # the corner has only 3 neighbours inside the grid
    for i in range(2):
        cells = mask[i].flatten().nonzero()[:, 0]
        offsets = rel[i].flatten(1)[:, cells].T  # (n, 2)
        assert torch.allclose(GRID.to_metres(cells, offsets), xy[i].expand(len(cells), 2))  # every one leads there
        assert (rel[i].flatten(1)[:, ~mask[i].flatten()] == 0).all()
    own, own_mask = around(cell, off, 0, GRID.h, GRID.w)
    assert (own_mask.flatten(1).sum(1) == 1).all() and (own_mask.flatten(1).int().argmax(1) == cell).all()
    assert torch.allclose(own.flatten(2)[torch.arange(2), :, cell], off)


def test_a_name_registered_twice_is_refused():
    reg: Registry[int] = Registry("pooling")
    reg.register("mean")(lambda: 1)
    with pytest.raises(ValueError, match="pooling 'mean' is registered twice"):
        reg.register("mean")(lambda: 2)
    assert reg.build("mean") == 1
    with pytest.raises(ValueError, match="unknown pooling 'max'; valid: mean"):
        reg.build("max")
