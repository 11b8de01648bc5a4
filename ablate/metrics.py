"""Evaluation metrics: pure functions on tensors, no I/O. Per-sample values; callers average.

Coordinates are the ego frame at t = 0 (x forward, y left, metres); rasters are the targets' grid.
"""

from __future__ import annotations

import math

import torch

from ablate.raster.frame import to_metres


def ade(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """ADE = (1/K) sum_k ||p_hat_k - p_k||_2, per sample. pred, gt: (N, K, 2) -> (N,)."""
    return (pred - gt).norm(dim=-1).mean(-1)


def fde(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """FDE = ||p_hat_K - p_K||_2, per sample -> (N,)."""
    return (pred[:, -1] - gt[:, -1]).norm(dim=-1)


def box_masks(xy: torch.Tensor, heading: torch.Tensor, length: float, width: float, size_px: int,
              m_per_px: float, ego_ahead_frac: float) -> torch.Tensor:
    """(N, K) boxes of length x width centred at xy with heading -> (N, K, H, W) bool pixel masks,
    a pixel belonging to a box when its centre does."""
    centres = torch.arange(size_px, dtype=xy.dtype) + 0.5
    # pixel centres in the ego frame: row r -> x, column c -> y
    px_x, px_y = to_metres(centres, centres, size_px, m_per_px, ego_ahead_frac)  # (H,), (W,)
    dx = px_x[None, None, :, None] - xy[..., 0, None, None]  # (N, K, H, 1)
    dy = px_y[None, None, None, :] - xy[..., 1, None, None]  # (N, K, 1, W)
    c, s = torch.cos(heading)[..., None, None], torch.sin(heading)[..., None, None]
    along, across = dx * c + dy * s, -dx * s + dy * c
    return (along.abs() <= length / 2) & (across.abs() <= width / 2)


def collision(ego_masks: torch.Tensor, objects: torch.Tensor, m_per_px: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The paper's collision: (1/K) sum_k sum_ij B_k(i, j) B^gt_k(i, j), the overlap of the predicted ego box
    with every other object's ground-truth box at the same step, here in m^2; and whether any step overlaps.
    ego_masks (N, K, H, W) bool, objects (N, K, H, W) in [0, 1] -> (N,), (N,) bool."""
    overlap = (ego_masks.float() * (objects > 0.5).float()).sum((2, 3)) * m_per_px**2  # (N, K)
    return overlap.mean(1), (overlap > 0).any(1)


def offroad(ego_masks: torch.Tensor, drivable: torch.Tensor) -> torch.Tensor:
    """Whether any predicted ego box has any pixel off the drivable area. drivable (N, H, W) in [0, 1] -> (N,)."""
    off = ego_masks & (drivable[:, None] < 0.5)
    return off.flatten(1).any(1)


def entropy(alpha: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """S(alpha) = -sum_i alpha_i log alpha_i (natural log) and S / log(l), per map. alpha (N, h, w)."""
    a = alpha.flatten(1)
    s = -(a * torch.log(a.clamp_min(1e-30))).sum(1)
    return s, s / math.log(a.shape[1])


def cause_scores(alpha: torch.Tensor, cause: torch.Tensor) -> dict[str, torch.Tensor]:
    """Attention against the expert's true causes. cause (N, h, w): each cell's coverage by the cause mask.

    mass = sum_i alpha_i c_i; share = mean_i c_i (the mass uniform attention would put there);
    lift = mass / share (1 = no better than uniform); hit = the attention peak lies on the cause.
    Samples whose cause covers nothing get NaN."""
    a, c = alpha.flatten(1), cause.flatten(1)
    mass = (a * c).sum(1)
    share = c.mean(1)
    empty = share <= 0
    nan = torch.full_like(mass, float("nan"))
    hit = (c.gather(1, a.argmax(1, keepdim=True))[:, 0] > 0).float()
    return {"cause_mass": torch.where(empty, nan, mass), "cause_lift": torch.where(empty, nan, mass / share.clamp_min(1e-12)),
            "cause_hit": torch.where(empty, nan, hit)}


def road_ahead(route: torch.Tensor, speed: torch.Tensor, horizon_s: float, stride: int, size_px: int, m_per_px: float,
               ego_ahead_frac: float, min_reach_m: float = 5.0) -> torch.Tensor:
    """A trivial attention map: its mass on the ego's own route ahead, as far as its current speed carries it over
    the plan's horizon (at least `min_reach_m`), pooled to the grid; uniform where that strip is empty.
    route (N, H, W) in [0, 1] (the input's route channel), speed (N,) m/s -> (N, h, w) summing to 1."""
    from ablate.raster.frame import to_metres

    H = route.shape[-1]
    rows = torch.arange(H, dtype=torch.float32) + 0.5
    x, _ = to_metres(torch.zeros(()), rows, size_px, m_per_px, ego_ahead_frac)  # (H,) metres ahead of each row
    reach = torch.clamp(speed.float() * horizon_s, min=min_reach_m)
    ahead = (x[None, :] >= 0) & (x[None, :] <= reach[:, None])  # (N, H)
    m = route.float() * ahead[:, :, None]
    m = torch.nn.functional.avg_pool2d(m[:, None], stride)[:, 0] if stride > 1 else m
    total = m.flatten(1).sum(1)
    uniform = torch.full_like(m, 1.0 / m[0].numel())
    return torch.where(total[:, None, None] > 0, m / total.clamp_min(1e-12)[:, None, None], uniform)


def lift_over_baseline(alpha: torch.Tensor, baseline: torch.Tensor, cause: torch.Tensor) -> torch.Tensor:
    """A map's mass on the cause over the best trivial map's (uniform, or `baseline`): 1 = no better than the
    better of the two. NaN where the cause covers nothing."""
    a, b, c = alpha.flatten(1), baseline.flatten(1), cause.flatten(1)
    share = c.mean(1)
    best = torch.maximum(share, (b * c).sum(1))
    return torch.where(share <= 0, torch.full_like(share, float("nan")), (a * c).sum(1) / best.clamp_min(1e-12))


def constant_velocity(ego_past: torch.Tensor, steps: int, dt: float) -> torch.Tensor:
    """The floor every model must beat: keep the current speed and heading. ego_past (N, P, 4) -> (N, K, 2)."""
    v = ego_past[:, -1, 3]  # current speed, m/s; heading 0 in the ego frame
    k = torch.arange(1, steps + 1, dtype=ego_past.dtype) * dt
    return torch.stack([v[:, None] * k, torch.zeros_like(v)[:, None] * k], -1)


DECISION_M = 1.0  # a sample is a decision when the expert's plan departs from constant velocity by more than this


def decision(gt: torch.Tensor, cv: torch.Tensor, threshold_m: float = DECISION_M) -> torch.Tensor:
    """Samples where the expert's plan departs from constant velocity by more than threshold_m at some step
    (braking for a light, a lead car or a pedestrian, nudging, turning). (N, K, 2) x2 -> (N,) bool."""
    return (gt - cv).norm(dim=-1).amax(-1) > threshold_m


def implied_speed_error(pred: torch.Tensor, gt: torch.Tensor, dt: float) -> torch.Tensor:
    """|speed implied by the first predicted waypoint - the expert's|, m/s: does the model know its own speed?"""
    return ((pred[:, 0].norm(dim=-1) - gt[:, 0].norm(dim=-1)) / dt).abs()
