"""Metric formulas against hand-computed cases."""

import math

import pytest
import torch

from ablate import metrics


def test_ade_fde_of_a_known_offset():
    gt = torch.zeros(1, 10, 2)
    gt[..., 0] = torch.arange(1, 11, dtype=torch.float32)
    pred = gt.clone()
    pred[..., 1] += 0.5  # half a metre to the left at every step
    pred[0, -1, 1] += 1.5  # and two at the last
    assert math.isclose(metrics.ade(pred, gt).item(), (9 * 0.5 + 2.0) / 10, rel_tol=1e-6)
    assert math.isclose(metrics.fde(pred, gt).item(), 2.0, rel_tol=1e-6)


def test_entropy_uniform_is_log_l_and_one_hot_is_zero():
    uniform = torch.full((1, 4, 5), 1 / 20)
    s, s_norm = metrics.entropy(uniform)
    assert math.isclose(s.item(), math.log(20), rel_tol=1e-6) and math.isclose(s_norm.item(), 1.0, rel_tol=1e-6)
    one = torch.zeros(1, 4, 5)
    one[0, 2, 3] = 1.0
    assert metrics.entropy(one)[0].item() == 0.0


def test_overlapping_boxes_give_a_known_collision():
    size, mpp = 40, 0.5
    # ego box 4 m x 2 m centred 5 m ahead, heading forward: rows 19.x..., in pixels 8 x 4
    xy, heading = torch.tensor([[[5.0, 0.0]]]), torch.zeros(1, 1)
    ego = metrics.box_masks(xy, heading, 4.0, 2.0, size, mpp, 0.8)
    assert ego.sum() == 8 * 4
    objects = torch.zeros(1, 1, size, size)
    rows, cols = torch.nonzero(ego[0, 0], as_tuple=True)
    objects[0, 0, rows.min() : rows.min() + 2, :] = 1.0  # the object covers the box's front two rows
    col, rate = metrics.collision(ego, objects, mpp)
    assert math.isclose(col.item(), 2 * 4 * mpp**2, rel_tol=1e-6) and bool(rate.item())
    col, rate = metrics.collision(ego, torch.zeros_like(objects), mpp)
    assert col.item() == 0 and not bool(rate.item())


def test_box_mask_is_where_the_box_is():
    m = metrics.box_masks(torch.tensor([[[0.0, 0.0]]]), torch.tensor([[math.pi / 2]]), 4.0, 2.0, 40, 0.5, 0.8)
    rows, cols = torch.nonzero(m[0, 0], as_tuple=True)
    assert (rows.max() - rows.min() + 1, cols.max() - cols.min() + 1) == (4, 8)  # turned 90 degrees: wide
    assert math.isclose(rows.float().mean().item(), 40 * 0.8 - 0.5) and math.isclose(cols.float().mean().item(), 19.5)


def test_cause_scores_on_hand_made_maps():
    cause = torch.zeros(1, 4, 4)
    cause[0, 0, :2] = 1.0  # 2 of 16 cells
    on = torch.zeros(1, 4, 4)
    on[0, 0, 0] = 1.0
    s = metrics.cause_scores(on, cause)
    assert math.isclose(s["cause_mass"].item(), 1.0) and math.isclose(s["cause_lift"].item(), 16 / 2)
    assert s["cause_hit"].item() == 1.0
    uniform = torch.full((1, 4, 4), 1 / 16)
    assert math.isclose(metrics.cause_scores(uniform, cause)["cause_lift"].item(), 1.0, rel_tol=1e-6)
    off = torch.zeros(1, 4, 4)
    off[0, 3, 3] = 1.0
    s = metrics.cause_scores(off, cause)
    assert s["cause_hit"].item() == 0.0 and s["cause_mass"].item() == 0.0
    assert math.isnan(metrics.cause_scores(off, torch.zeros(1, 4, 4))["cause_lift"].item())


def test_constant_velocity_keeps_speed_and_heading():
    past = torch.zeros(1, 5, 4)
    past[0, -1, 3] = 10.0
    cv = metrics.constant_velocity(past, 10, 0.2)
    assert torch.allclose(cv[0, :, 0], torch.arange(1, 11) * 2.0) and (cv[0, :, 1] == 0).all()


def test_offroad_flags_a_box_off_the_drivable_area():
    ego = metrics.box_masks(torch.tensor([[[5.0, 0.0]]]), torch.zeros(1, 1), 4.0, 2.0, 40, 0.5, 0.8)
    road = torch.ones(1, 40, 40)
    assert not metrics.offroad(ego, road).item()
    road[:, :, 21:] = 0.0  # the road ends just right of the box's centre line
    assert metrics.offroad(ego, road).item()


def test_the_heading_loss_wraps_at_pi():
    from types import SimpleNamespace

    from ablate import losses

    cell = torch.zeros(1, 1, dtype=torch.long)
    out = SimpleNamespace(heading=torch.full((1, 1, 2, 2), math.pi - 0.05))
    t = SimpleNamespace(cell=cell, heading=torch.full((1, 1), -math.pi + 0.05))
    assert math.isclose(losses.heading(out, t).item(), 0.1, rel_tol=1e-4)  # 0.1 rad across the wrap, not 2 pi - 0.1


def test_the_l1_waypoint_loss_is_metres_of_the_soft_argmax():
    from types import SimpleNamespace

    from ablate import losses

    out = SimpleNamespace(soft_waypoints=torch.tensor([[[1.0, 0.5]]]))
    t = SimpleNamespace(xy=torch.tensor([[[2.0, 0.0]]]))
    assert math.isclose(losses.waypoint_l1(out, t).item(), 1.5)


def test_the_offset_loss_reads_the_expert_s_cell_and_with_reach_its_neighbours():
    from types import SimpleNamespace

    from ablate import losses

    # a 3 x 3 grid, the waypoint in the centre cell at offset (0.4, -0.2); every predicted offset is zero
    cell, off = torch.tensor([[4]]), torch.tensor([[[0.4, -0.2]]])
    t = SimpleNamespace(cell=cell, offset=off)
    zero = torch.zeros(1, 1, 2, 3, 3)
    own = losses.offset(SimpleNamespace(offset=zero, offset_reach=0), t)
    assert math.isclose(own.item(), (0.4 + 0.2) / 2, rel_tol=1e-6)  # ChauffeurNet: the expert's cell only
    # reach 1: all nine cells, each target the waypoint seen from that cell: (0.4 + dc, -0.2 + dr), dc, dr in -1..1
    want = sum(abs(0.4 + d) + abs(-0.2 + d) for d in (-1, 0, 1)) * 3 / 18
    near = losses.offset(SimpleNamespace(offset=zero, offset_reach=1), t)
    assert math.isclose(near.item(), want, rel_tol=1e-6)
    exact = zero.clone()  # offsets that point at the waypoint from every neighbour: no loss
    exact[0, 0, 0] = 0.4 + torch.tensor([-1.0, 0.0, 1.0])[None, :].expand(3, 3) * -1
    exact[0, 0, 1] = -0.2 + torch.tensor([-1.0, 0.0, 1.0])[:, None].expand(3, 3) * -1
    assert losses.offset(SimpleNamespace(offset=exact, offset_reach=1), t).item() < 1e-6


def test_the_road_ahead_map_covers_the_route_as_far_as_the_speed_carries_it():
    """size 40 px at 0.5 m/px, the ego at row 32: a route strip down the middle; at 5 m/s over 2 s the map puts its
    mass on the strip's rows 10 m ahead and no further, none behind; a standing ego gets the 5 m minimum."""
    from ablate.raster.frame import to_metres

    route = torch.zeros(2, 40, 40)
    route[:, :, 18:22] = 1.0
    m = metrics.road_ahead(route, torch.tensor([5.0, 0.0]), 2.0, 1, 40, 0.5, 0.8)
    assert torch.allclose(m.flatten(1).sum(1), torch.ones(2))
    x, _ = to_metres(0.0, torch.arange(40) + 0.5, 40, 0.5, 0.8)
    rows = m.sum(2)  # (2, H): mass per row
    assert (rows[0][(x > 10.0) | (x < 0)] == 0).all() and (rows[0][(x >= 0) & (x <= 10.0)] > 0).all()
    assert (rows[1][x > 5.0] == 0).all() and rows[1][(x >= 0) & (x <= 5.0)].sum() == pytest.approx(1.0)
    assert (m[:, :, :18] == 0).all()  # off the route: nothing
    empty = metrics.road_ahead(torch.zeros(1, 40, 40), torch.tensor([5.0]), 2.0, 4, 40, 0.5, 0.8)
    assert torch.allclose(empty, torch.full((1, 10, 10), 0.01))  # no route in view: uniform


def test_lift_over_the_best_trivial_map():
    cause = torch.zeros(3, 4, 4)
    cause[:, 0, 0] = 1.0  # one cell of 16
    road = torch.zeros(3, 4, 4)
    road[:, 0, :] = 0.25  # a road-ahead map with a quarter of its mass on the cause: lift 4 over uniform
    on_cause = torch.zeros(3, 4, 4)
    on_cause[:, 0, 0] = 1.0
    uniform = torch.full((3, 4, 4), 1 / 16)
    got = metrics.lift_over_baseline(torch.stack([on_cause[0], road[0], uniform[0]]), road, cause)
    assert got.tolist() == pytest.approx([4.0, 1.0, 0.25])  # all on it: 4x the road's; the road itself: 1
    weak = torch.zeros(1, 4, 4)
    weak[0, 3, :] = 0.25  # a baseline that misses the cause: uniform is the better one, lift over it as before
    assert metrics.lift_over_baseline(on_cause[:1], weak, cause[:1]).item() == pytest.approx(16.0)
    assert math.isnan(metrics.lift_over_baseline(on_cause[:1], road[:1], torch.zeros(1, 4, 4)).item())
