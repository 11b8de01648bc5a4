"""Waypoint decoders: the heatmap and offset maps of AgentRNN -> ego-frame metres.

`argmax` is the model's own decoder (ChauffeurNet: the peak cell plus its sub-cell offset); the others
decompose its error in evaluation (which part is the cell choice, which the offset)."""

from __future__ import annotations

import torch

from ablate.models.grid import Grid


def _offset_at(offset: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """offset (B, K, 2, h, w) read at flat cells idx (B, K) -> (B, K, 2)."""
    return offset.flatten(3).gather(3, idx[:, :, None, None].expand(-1, -1, 2, 1))[..., 0]


def argmax(logits: torch.Tensor, offset: torch.Tensor, grid: Grid) -> torch.Tensor:
    """The peak cell + its predicted offset. logits (B, K, h, w), offset (B, K, 2, h, w) -> (B, K, 2) m."""
    idx = logits.flatten(2).argmax(-1)  # (B, K)
    return grid.to_metres(idx, _offset_at(offset, idx))


def argmax_centre(logits: torch.Tensor, offset: torch.Tensor, grid: Grid) -> torch.Tensor:
    """The peak cell's centre (zero offset): what the offsets add."""
    idx = logits.flatten(2).argmax(-1)
    return grid.to_metres(idx, torch.zeros(*idx.shape, 2, dtype=offset.dtype))


def true_cell(offset: torch.Tensor, cell: torch.Tensor, grid: Grid) -> torch.Tensor:
    """The expert's cell with the predicted offset there: the error left when the cell choice is perfect."""
    return grid.to_metres(cell, _offset_at(offset, cell))


def soft_argmax(logits: torch.Tensor, offset: torch.Tensor, grid: Grid) -> torch.Tensor:
    """The probability-weighted mean of every cell's centre plus offset (differentiable)."""
    b, k, h, w = logits.shape
    p = torch.softmax(logits.flatten(2), -1)  # (B, K, h*w), softmax over all cells
    cells = torch.arange(h * w, device=logits.device).expand(b, k, -1)  # (B, K, h*w)
    xy = grid.to_metres(cells, offset.flatten(3).transpose(2, 3))  # (B, K, h*w, 2)
    return (p.unsqueeze(-1) * xy).sum(2)


DECODERS = {"argmax": argmax, "argmax_centre": argmax_centre, "soft_argmax": soft_argmax}
