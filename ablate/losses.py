"""One pure function per loss term (ChauffeurNet's imitation and environment losses, PerceptionRNN's
object loss, an optional entropy penalty on attention). Each takes the model output and the targets
prepared by `targets()`, and returns a scalar."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.nn import functional as F

from ablate.models.driver import DriverOutput
from ablate.models.grid import Grid, around
from ablate.raster.channels import target_names
from ablate.recipe import LossWeights


@dataclass
class Targets:
    cell: torch.Tensor  # (B, K) flat cell of the expert's waypoint
    cell_dist: torch.Tensor | None  # (B, K, h*w) the waypoint target as a distribution (waypoint_sigma > 0) or None
    xy: torch.Tensor  # (B, K, 2) the expert's waypoints, ego-frame metres
    offset: torch.Tensor  # (B, K, 2) its offset inside the cell
    heading: torch.Tensor  # (B, K) radians
    speed: torch.Tensor  # (B, K) m/s
    ego_box: torch.Tensor  # (B, K, h, w) in [0, 1], the ego box pooled to the grid
    objects: torch.Tensor  # (B, K, h, w) other objects' boxes
    offroad: torch.Tensor  # (B, h, w) 1 - drivable
    off_geometry: torch.Tensor  # (B, h, w) 1 - the union of the expert's future boxes (its path geometry)
    cause: torch.Tensor  # (B, h, w) the cause mask's coverage of each cell


def _gaussian_cells(xy: torch.Tensor, grid: Grid, sigma: float) -> torch.Tensor:
    """(B, K, 2) metres -> (B, K, h*w): a Gaussian of `sigma` cells around each point, normalised over the grid."""
    fc, fr = grid.to_grid(xy)
    rows = torch.arange(grid.h, dtype=xy.dtype) + 0.5
    cols = torch.arange(grid.w, dtype=xy.dtype) + 0.5
    d2 = (rows[:, None] - fr[..., None, None]) ** 2 + (cols[None, :] - fc[..., None, None]) ** 2  # (B, K, h, w)
    return torch.softmax((-0.5 * d2 / sigma**2).flatten(2), -1)


def targets(batch: dict[str, torch.Tensor], grid: Grid, steps: int, sigma: float = 0.0) -> Targets:
    names = target_names(steps)
    t = batch["targets"].float() / 255.0
    pooled = F.avg_pool2d(t, grid.stride) if grid.stride > 1 else t  # (B, T, h, w)
    ego = pooled[:, names.index("ego_box_k1") : names.index("ego_box_k1") + steps]
    objects = pooled[:, names.index("objects_k1") : names.index("objects_k1") + steps]
    fut = batch["ego_future"].float()
    cell, offset = grid.to_cells(fut[..., :2])
    dist = _gaussian_cells(fut[..., :2], grid, sigma) if sigma > 0 else None
    return Targets(cell, dist, fut[..., :2], offset, fut[..., 2], fut[..., 3], ego, objects,
                   1.0 - pooled[:, names.index("drivable")],
                   1.0 - ego.amax(1), pooled[:, names.index("cause")])


def _at(maps: torch.Tensor, cell: torch.Tensor) -> torch.Tensor:
    """(B, K, [C,] h, w) maps read at the target cell -> (B, K[, C])."""
    if maps.dim() == 5:
        return maps.flatten(3).gather(3, cell[:, :, None, None].expand(-1, -1, maps.shape[2], 1))[..., 0]
    return maps.flatten(2).gather(2, cell[..., None])[..., 0]


def waypoint(out: DriverOutput, t: Targets) -> torch.Tensor:
    """Cross-entropy of the waypoint heatmap (a softmax over all h*w cells) against the expert's cell, or
    against a Gaussian around the expert's waypoint (loss.waypoint_sigma > 0)."""
    logits = out.waypoint_logits.flatten(2).flatten(0, 1)  # (B*K, h*w)
    if t.cell_dist is not None:
        return -(t.cell_dist.flatten(0, 1) * torch.log_softmax(logits, -1)).sum(-1).mean()
    return F.cross_entropy(logits, t.cell.flatten())


def waypoint_l1(out: DriverOutput, t: Targets) -> torch.Tensor:
    """L1 in metres of the soft-argmax waypoints: a gradient towards the right distance, not only the right cell."""
    return (out.soft_waypoints - t.xy).abs().sum(-1).mean()


def offset(out: DriverOutput, t: Targets) -> torch.Tensor:
    """L1 of the offset at the expert's cell (ChauffeurNet) and, with model.offset_reach r > 0, at every cell
    within r of it, each trained to point at the expert's waypoint: whichever of them the decoder's argmax
    picks, its offset leads there (a waypoint near a cell's edge is otherwise lost to the neighbour's centre)."""
    h, w = out.offset.shape[-2:]
    target, mask = around(t.cell, t.offset, out.offset_reach, h, w)  # (B, K, 2, h, w), (B, K, h, w)
    return ((out.offset - target).abs() * mask.unsqueeze(2)).sum() / (2 * mask.sum())


def heading(out: DriverOutput, t: Targets) -> torch.Tensor:
    """L1 of the heading at the expert's cell, on the wrapped angle difference."""
    d = _at(out.heading, t.cell) - t.heading
    return torch.atan2(torch.sin(d), torch.cos(d)).abs().mean()


def speed(out: DriverOutput, t: Targets) -> torch.Tensor:
    return (_at(out.speed, t.cell) - t.speed).abs().mean()


def box(out: DriverOutput, t: Targets) -> torch.Tensor:
    """Per-cell binary cross-entropy of the ego box heatmap B_k against the expert's box."""
    return F.binary_cross_entropy_with_logits(out.box_logits, t.ego_box)


def collision(out: DriverOutput, t: Targets) -> torch.Tensor:
    """Predicted ego box x other objects' future boxes, same step: mean over cells, steps, samples."""
    return (torch.sigmoid(out.box_logits) * t.objects).mean()


def onroad(out: DriverOutput, t: Targets) -> torch.Tensor:
    """Predicted ego box outside the drivable area."""
    return (torch.sigmoid(out.box_logits) * t.offroad.unsqueeze(1)).mean()


def geometry(out: DriverOutput, t: Targets) -> torch.Tensor:
    """Predicted ego box outside the expert's future path geometry."""
    return (torch.sigmoid(out.box_logits) * t.off_geometry.unsqueeze(1)).mean()


def perception(out: DriverOutput, t: Targets) -> torch.Tensor:
    """PerceptionRNN: other agents' future box heatmaps (zero for variants without the branch)."""
    if out.object_logits is None:
        return out.box_logits.new_zeros(())
    return F.binary_cross_entropy_with_logits(out.object_logits, t.objects)


def entropy(out: DriverOutput, t: Targets) -> torch.Tensor:
    """Mean entropy S(alpha) of the attention maps (zero without attention)."""
    if out.attention is None:
        return out.box_logits.new_zeros(())
    a = out.attention.flatten(1)
    return -(a * torch.log(a.clamp_min(1e-12))).sum(1).mean()


TERMS = {"waypoint": waypoint, "waypoint_l1": waypoint_l1, "offset": offset, "heading": heading, "speed": speed, "box": box,
         "collision": collision, "onroad": onroad, "geometry": geometry, "perception": perception, "entropy": entropy}


def total(out: DriverOutput, t: Targets, w: LossWeights) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The weighted sum and every term (unweighted, detached) for reporting."""
    terms = {name: fn(out, t) for name, fn in TERMS.items()}
    loss = sum(getattr(w, name) * v for name, v in terms.items())
    return loss, {name: v.detach() for name, v in terms.items()}
