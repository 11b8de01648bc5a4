"""Spatial attention kinds. Each maps features F (B, d, h, w) to weights alpha (B, h, w) that sum to
one over all h*w positions: a softmax over the flattened grid, not over one axis (paper sec. 3.2). The layer that
makes the logit has no bias: a softmax over positions is blind to a shift shared by all of them, so a bias there could
never learn."""

from __future__ import annotations

import torch
from torch import nn

from ablate.nn.registry import Registry

ATTENTION: Registry[nn.Module | None] = Registry("attention kind")


def spatial_softmax(logits: torch.Tensor) -> torch.Tensor:
    """(B, 1, h, w) or (B, h, w) logits -> (B, h, w) weights summing to 1 over h*w."""
    if logits.dim() == 4:
        logits = logits.squeeze(1)
    b, h, w = logits.shape
    return torch.softmax(logits.reshape(b, h * w), dim=1).reshape(b, h, w)  # (B, h*w) -> (B, h, w)


class _Attention(nn.Module):
    def __init__(self, logits: nn.Module) -> None:
        super().__init__()
        self.logits = logits

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return spatial_softmax(self.logits(f))


@ATTENTION.register("none")
def _none(d: int, hidden: int, norm: str = "batch") -> None:
    return None


@ATTENTION.register("mlp")
def _mlp(d: int, hidden: int, norm: str = "batch") -> nn.Module:
    """alpha_i = f_MLP(f_i): a per-location MLP (1x1 convolutions), the paper's B and its "local" C/D."""
    return _Attention(nn.Sequential(nn.Conv2d(d, hidden, 1), nn.ReLU(inplace=True),
                                    nn.Conv2d(hidden, 1, 1, bias=False)))


@ATTENTION.register("local")
def _local(d: int, hidden: int, norm: str = "batch") -> nn.Module:
    """A 3x3 context around each location (Seo et al. 2016)."""
    return _Attention(nn.Sequential(nn.Conv2d(d, hidden, 3, padding=1), nn.ReLU(inplace=True),
                                    nn.Conv2d(hidden, 1, 1, bias=False)))


class AtrousLogits(nn.Module):
    """Atrous spatial attention (paper Fig. 4, after Chen et al. 2017): parallel 1x1, 3x3 rate 2 and
    3x3 rate 4 convolutions with d filters and batch norm, concatenated, then a 1x1 to one logit."""

    def __init__(self, d: int, norm: str = "batch") -> None:
        super().__init__()

        def branch(k: int, rate: int) -> nn.Module:
            # norm=group: the same statistics in training and evaluation at the small batches of a CPU
            bn = nn.BatchNorm2d(d) if norm == "batch" else nn.GroupNorm(max(1, d // 8), d)
            return nn.Sequential(nn.Conv2d(d, d, k, padding=rate if k == 3 else 0, dilation=rate, bias=False),
                                 bn, nn.ReLU(inplace=True))

        self.branches = nn.ModuleList([branch(1, 1), branch(3, 2), branch(3, 4)])
        self.out = nn.Conv2d(3 * d, 1, 1, bias=False)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.out(torch.cat([b(f) for b in self.branches], dim=1))  # (B, 3d, h, w) -> (B, 1, h, w)


@ATTENTION.register("atrous")
def _atrous(d: int, hidden: int, norm: str = "batch") -> nn.Module:
    return _Attention(AtrousLogits(d, norm))


def attend(alpha: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    """Attended features a_i = l * alpha_i * f_i, l = h*w: scaled by l so that uniform attention
    reproduces F exactly (the paper's a_i = alpha_i f_i would shrink features by 1/l)."""
    l = alpha.shape[-2] * alpha.shape[-1]
    return f * (alpha.unsqueeze(1) * l)  # (B, d, h, w)
