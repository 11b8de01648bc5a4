"""The decoders and the diagnostics built on them, against hand-made logits (cells of 2 m: stride 4 at 0.5 m/px)."""

import math

import torch

from ablate import losses, metrics
from ablate.models import decode
from ablate.models.grid import Grid

GRID = Grid(size_px=96, m_per_px=0.5, ego_ahead_frac=0.8, stride=4)  # 24 x 24 cells of 2 m
CELL_M = GRID.stride * GRID.m_per_px


def truth(k: int = 10) -> torch.Tensor:
    """Waypoints at cell centres straight ahead: 2 m, 4 m, ..."""
    xy = torch.zeros(1, k, 2)
    xy[0, :, 0] = torch.arange(1, k + 1) * CELL_M
    cell, off = GRID.to_cells(xy)
    return GRID.to_metres(cell, torch.zeros_like(off))  # snapped to the centres


def peaked(cells: torch.Tensor, value: float = 50.0) -> torch.Tensor:
    logits = torch.zeros(1, cells.shape[1], GRID.h, GRID.w)
    logits.flatten(2).scatter_(2, cells[..., None], value)
    return logits


def test_a_one_hot_peak_on_the_true_cell_gives_zero_under_every_decoder():
    gt = truth()
    cell, _ = GRID.to_cells(gt)
    logits, offset = peaked(cell, 1e4), torch.zeros(1, 10, 2, GRID.h, GRID.w)
    for name, fn in decode.DECODERS.items():
        assert metrics.ade(fn(logits, offset, GRID), gt).item() < 1e-4, name
    assert metrics.ade(decode.true_cell(offset, cell, GRID), gt).item() < 1e-6


def test_a_peak_one_cell_off_gives_two_metres_under_argmax_and_the_true_cell_decoder_is_exact():
    gt = truth()
    cell, _ = GRID.to_cells(gt)
    offset = torch.zeros(1, 10, 2, GRID.h, GRID.w)
    off_by_one = peaked(cell + 1)  # one column over: 2 m to the side
    assert math.isclose(metrics.ade(decode.argmax(off_by_one, offset, GRID), gt).item(), CELL_M, rel_tol=1e-6)
    assert math.isclose(metrics.ade(decode.argmax_centre(off_by_one, offset, GRID), gt).item(), CELL_M, rel_tol=1e-6)
    assert metrics.ade(decode.true_cell(offset, cell, GRID), gt).item() < 1e-6


def test_the_offset_moves_the_argmax_decoder_and_not_the_centre_one():
    gt = truth(1)
    cell, _ = GRID.to_cells(gt)
    offset = torch.zeros(1, 1, 2, GRID.h, GRID.w)
    offset[:, :, 1] = -0.25  # a quarter cell up the image: 0.5 m further ahead
    pred = decode.argmax(peaked(cell), offset, GRID)
    assert torch.allclose(pred - gt, torch.tensor([[[0.25 * CELL_M, 0.0]]]), atol=1e-5)
    assert torch.allclose(decode.argmax_centre(peaked(cell), offset, GRID), gt, atol=1e-5)


def test_soft_argmax_over_a_symmetric_pair_of_cells_is_their_midpoint():
    gt = truth(1)
    cell, _ = GRID.to_cells(gt)
    logits = torch.full((1, 1, GRID.h, GRID.w), -1e4)
    logits.flatten(2)[0, 0, cell[0, 0] - 1] = 0.0
    logits.flatten(2)[0, 0, cell[0, 0] + 1] = 0.0  # one cell left, one right, equal weight
    soft = decode.soft_argmax(logits, torch.zeros(1, 1, 2, GRID.h, GRID.w), GRID)
    assert torch.allclose(soft, gt, atol=1e-4)
    assert math.isclose(metrics.ade(decode.argmax(logits, torch.zeros(1, 1, 2, GRID.h, GRID.w), GRID), gt).item(),
                        CELL_M, rel_tol=1e-5)  # argmax picks one of the two


def test_gaussian_cell_targets_sum_to_one_and_peak_on_the_true_cell():
    gt = truth(3)
    cell, _ = GRID.to_cells(gt)
    dist = losses._gaussian_cells(gt, GRID, 1.0)
    assert torch.allclose(dist.sum(-1), torch.ones(1, 3)) and torch.equal(dist.argmax(-1), cell)
    sharp = losses._gaussian_cells(gt, GRID, 0.05)
    assert torch.allclose(sharp.max(-1).values, torch.ones(1, 3), atol=1e-4)  # a tiny sigma is the one-hot target


def test_decision_samples_and_the_implied_speed():
    cv = torch.zeros(1, 10, 2)
    cv[0, :, 0] = torch.arange(1, 11) * 2.0  # 10 m/s
    braking = cv.clone()
    braking[0, -1, 0] -= 1.5
    assert metrics.decision(torch.cat([cv, braking]), torch.cat([cv, cv])).tolist() == [False, True]
    fast = cv * 1.5  # first waypoint 3 m in 0.2 s instead of 2 m: 5 m/s too fast
    assert math.isclose(metrics.implied_speed_error(fast, cv, 0.2).item(), 5.0, rel_tol=1e-5)
