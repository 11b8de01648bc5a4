"""Positional encodings appended to the attended features before the bottleneck (paper sec. 3.2). Each registry
entry builds a module that appends its `channels` planes to a (B, C, h, w) input."""

from __future__ import annotations

import torch
from torch import nn

from ablate.nn.registry import Registry

POSENC: Registry[nn.Module] = Registry("positional encoding")


def fourier_basis(h: int, w: int, d: int) -> torch.Tensor:
    """(d, h, w): the four Fourier families sin(x/f_u), cos(x/f_u), sin(y/f_u), cos(y/f_u), f_u = 1000^u,
    u = 0, 4/d, 8/d, ..., (d - 4)/d: d/4 wavelengths per family, so d channels in all (the paper lists
    u up to d/d, one more than d channels hold). x is the column index, y the row index of a cell."""
    if d % 4 or d <= 0:
        raise ValueError(f"the Fourier positional encoding needs a positive multiple of 4 channels, got {d}")
    u = torch.arange(0, d, 4, dtype=torch.float64) / d  # (d/4,)
    f = 1000.0 ** u
    y, x = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    xs, ys = x[None] / f[:, None, None], y[None] / f[:, None, None]  # (d/4, h, w)
    return torch.cat([xs.sin(), xs.cos(), ys.sin(), ys.cos()], 0).float()


class NoEncoding(nn.Module):
    channels = 0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x


class FourierEncoding(nn.Module):
    """[x_i; v_i]: the Fourier basis of the cell's position appended to its features."""

    def __init__(self, d: int, h: int, w: int) -> None:
        super().__init__()
        self.channels = d
        self.register_buffer("basis", fourier_basis(h, w, d), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, self.basis.expand(len(x), -1, -1, -1)], 1)  # (B, C + d, h, w)


@POSENC.register("none")
def _none(d: int, h: int, w: int) -> nn.Module:
    return NoEncoding()


@POSENC.register("fourier")
def _fourier(d: int, h: int, w: int) -> nn.Module:
    return FourierEncoding(d, h, w)
