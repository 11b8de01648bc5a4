"""Ego-frame metres <-> the feature grid: which cell a waypoint falls in and where inside it."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ablate.raster.frame import to_metres, to_px


@dataclass(frozen=True)
class Grid:
    size_px: int
    m_per_px: float
    ego_ahead_frac: float
    stride: int

    @property
    def h(self) -> int:
        return self.size_px // self.stride

    @property
    def w(self) -> int:
        return self.size_px // self.stride

    def to_grid(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., 2) ego frame (x forward, y left, m) -> continuous (column, row) in cells, edges at integers:
        cell (r, c) spans [c, c + 1) x [r, r + 1), its centre at (c + 0.5, r + 0.5). Heading up: ahead is row 0."""
        col, row = to_px(xy[..., 0], xy[..., 1], self.size_px, self.m_per_px, self.ego_ahead_frac)  # edges: 0 .. size_px
        return col / self.stride, row / self.stride

    def to_cells(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., 2) ego frame -> flat cell index (...) and offset (..., 2) in cells, (column, row), in
        [-0.5, 0.5) from the cell's centre."""
        fc, fr = self.to_grid(xy)
        ci = fc.floor().clamp(0, self.w - 1)
        ri = fr.floor().clamp(0, self.h - 1)
        offset = torch.stack([fc - ci - 0.5, fr - ri - 0.5], -1).clamp(-0.5, 0.5)
        return (ri * self.w + ci).long(), offset

    def to_metres(self, index: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
        """Inverse of to_cells: flat cell index (...) + offset (..., 2) -> ego-frame (..., 2) metres."""
        ri, ci = (index // self.w).to(offset.dtype), (index % self.w).to(offset.dtype)
        col = (ci + 0.5 + offset[..., 0]) * self.stride
        row = (ri + 0.5 + offset[..., 1]) * self.stride
        x, y = to_metres(col, row, self.size_px, self.m_per_px, self.ego_ahead_frac)
        return torch.stack([x, y], -1)


def around(cell: torch.Tensor, offset: torch.Tensor, reach: int, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """A point given as its flat cell (...) and offset (..., 2), seen from every cell within `reach` cells of its
    own (a (2 reach + 1)^2 square): its offset from each such cell's centre (..., 2, h, w), zero elsewhere, and
    the mask of those cells (..., h, w). reach 0: the point's own cell and offset."""
    ri, ci = cell // w, cell % w
    dr = ri[..., None, None] - torch.arange(h, device=cell.device)[:, None]  # (..., h, 1) rows from each cell's
    dc = ci[..., None, None] - torch.arange(w, device=cell.device)[None, :]  # (..., 1, w)
    mask = (dr.abs() <= reach) & (dc.abs() <= reach)  # (..., h, w)
    rel = torch.stack([(offset[..., 0, None, None] + dc).expand(mask.shape),
                       (offset[..., 1, None, None] + dr).expand(mask.shape)], -3)
    return rel * mask.unsqueeze(-3), mask
