"""Convolutional building blocks."""

from __future__ import annotations

import torch
from torch import nn


def norm(c: int) -> nn.GroupNorm:
    """Group norm: the same statistics in training and evaluation, whatever the (small, CPU) batch."""
    return nn.GroupNorm(max(1, c // 8), c)


def conv_bn(c_in: int, c_out: int, k: int = 3, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    pad = dilation * (k // 2)
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, stride, pad, dilation=dilation, bias=False), norm(c_out))


class ResBlock(nn.Module):
    """Two 3x3 convolutions with an identity (or 1x1) skip; `dilation` widens the receptive field."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, dilation: int = 1) -> None:
        super().__init__()
        self.a = conv_bn(c_in, c_out, 3, stride, dilation)
        self.b = conv_bn(c_out, c_out, 3, 1, dilation)
        self.skip = nn.Identity() if stride == 1 and c_in == c_out else conv_bn(c_in, c_out, 1, stride)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.b(self.act(self.a(x))) + self.skip(x))


class ConvGRUCell(nn.Module):
    """A GRU whose gates are k x k convolutions: the recurrent core of AgentRNN and PerceptionRNN."""

    def __init__(self, c_in: int, hidden: int, kernel: int = 3) -> None:
        super().__init__()
        self.gates = nn.Conv2d(c_in + hidden, 2 * hidden, kernel, padding=kernel // 2)
        self.cand = nn.Conv2d(c_in + hidden, hidden, kernel, padding=kernel // 2)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        r, u = torch.sigmoid(self.gates(torch.cat([x, h], 1))).chunk(2, 1)
        c = torch.tanh(self.cand(torch.cat([x, r * h], 1)))
        return (1 - u) * h + u * c
