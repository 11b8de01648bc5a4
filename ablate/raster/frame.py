"""The one mapping between the ego frame and raster pixels, used by the renderer, the model's grid, the metrics
and the overlays. Ego frame: x forward, y left, metres, the ego at the origin heading up. Pixels: column and row
in *edge* coordinates - pixel i spans [i, i + 1), its centre at i + 0.5 - with the ego at column size / 2 and row
size * ego_ahead_frac. Plain arithmetic, so floats, numpy arrays and torch tensors all work."""

from __future__ import annotations

from typing import Any


def ego_px(size_px: int, ego_ahead_frac: float) -> tuple[float, float]:
    """Where the ego is: (column, row) in edge coordinates."""
    return size_px / 2, size_px * ego_ahead_frac


def to_px(x: Any, y: Any, size_px: int, m_per_px: float, ego_ahead_frac: float) -> tuple[Any, Any]:
    """Ego-frame metres -> (column, row) in edge coordinates."""
    col0, row0 = ego_px(size_px, ego_ahead_frac)
    return col0 - y / m_per_px, row0 - x / m_per_px


def to_metres(col: Any, row: Any, size_px: int, m_per_px: float, ego_ahead_frac: float) -> tuple[Any, Any]:
    """(column, row) in edge coordinates -> ego-frame metres (x, y); the inverse of `to_px`. A pixel's centre is
    at (col + 0.5, row + 0.5)."""
    col0, row0 = ego_px(size_px, ego_ahead_frac)
    return (row0 - row) * m_per_px, (col0 - col) * m_per_px
