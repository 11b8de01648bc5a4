"""FeatureNet: rasters (any channel subset) -> features F (B, d, H/stride, W/stride)."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from ablate.models.config import FeatureNetConfig
from ablate.nn.blocks import ResBlock, conv_bn


class FeatureNet(nn.Module):
    def __init__(self, c_in: int, cfg: FeatureNetConfig) -> None:
        super().__init__()
        self.stride = cfg.stride
        self.stem = nn.Sequential(conv_bn(c_in, cfg.width, 3), nn.ReLU(inplace=True))
        stages, c = [], cfg.width
        for _ in range(cfg.stride.bit_length() - 1):
            c_out = min(2 * c, max(cfg.out_channels, cfg.width))
            blocks = [ResBlock(c, c_out, stride=2)] + [ResBlock(c_out, c_out) for _ in range(cfg.blocks - 1)]
            stages.append(nn.Sequential(*blocks))
            c = c_out
        self.stages = nn.ModuleList(stages)
        self.context = nn.Sequential(*[ResBlock(c, c, dilation=d) for d in cfg.dilations])
        skip_c = cfg.width + sum(s[-1].b[0].out_channels for s in stages[:-1]) if stages else 0
        self.out = nn.Conv2d(c + skip_c, cfg.out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.stem(x)
        skips = [x]
        for stage in self.stages:
            x = stage(x)
            skips.append(x)
        x = self.context(x)
        h, w = x.shape[-2:]
        # multi-scale skips: every earlier stage pooled to the output grid and concatenated
        pooled = [F.adaptive_avg_pool2d(s, (h, w)) for s in skips[:-1]]
        return self.out(torch.cat([x] + pooled, 1))  # (B, d, h, w)
