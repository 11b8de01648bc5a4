"""The composed driving model: ChauffeurNet and its attention / bottleneck / perception variants.

    A  F_I = FeatureNet(I)                                   -> AgentRNN(F_I)
    B  alpha = att(F_I), A = alpha . F_I                     -> AgentRNN(A)
    C  A_I = alpha . F_I, z = sum_i g([a_i; v_i]), F_S = FeatureNet(S) -> AgentRNN([F_S; tile(z)])
    D  C + A_O = atrous(F_O) . F_O -> PerceptionRNN(A_O), and f'_i = [f_i; a_o,i] feeds the bottleneck
    E  D with atrous attention in the bottleneck;  F  E + Fourier positional encoding v_i
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ablate.models.config import ModelConfig
from ablate.models.featurenet import FeatureNet
from ablate.models.grid import Grid
from ablate.models.rnn import AgentRNN, PerceptionRNN
from ablate.nn.attention import ATTENTION, attend
from ablate.nn.posenc import POSENC, fourier_basis


@dataclass
class DriverOutput:
    """The same fields in training and evaluation; None where the variant has no such part."""

    waypoint_logits: torch.Tensor  # (B, K, h, w); softmax over h*w is the waypoint heatmap
    offset: torch.Tensor  # (B, K, 2, h, w) sub-cell offset (column, row) in cells
    heading: torch.Tensor  # (B, K, h, w) radians, ego frame
    speed: torch.Tensor  # (B, K, h, w) m/s
    box_logits: torch.Tensor  # (B, K, h, w) ego box heatmap logits
    waypoints: torch.Tensor  # (B, K, 2) decoded: argmax cell + its offset, ego-frame metres
    headings: torch.Tensor  # (B, K) at the argmax cell
    speeds: torch.Tensor  # (B, K)
    attention: torch.Tensor | None  # (B, h, w) the bottleneck's (or B's) attention, sums to 1
    object_attention: torch.Tensor | None  # (B, h, w) the object branch's attention
    object_logits: torch.Tensor | None  # (B, K, h, w) PerceptionRNN's other-agent box heatmaps


class Driver(nn.Module):
    def __init__(self, cfg: ModelConfig, channels: dict[str, list[int]], grid: Grid, steps: int) -> None:
        super().__init__()
        self.cfg, self.grid, self.steps = cfg, grid, steps
        d, fn = cfg.feature_net.out_channels, cfg.feature_net
        for name, idx in channels.items():
            self.register_buffer(f"idx_{name}", torch.tensor(idx, dtype=torch.long), persistent=False)
        self.features = FeatureNet(len(channels["bottleneck"]), fn)  # F_I
        self.perception = cfg.perception != "none"
        if self.perception:
            self.object_features = FeatureNet(len(channels["objects"]), fn)  # F_O
            self.object_attention = ATTENTION.build("atrous", d, cfg.attention_hidden)
            self.perception_rnn = PerceptionRNN(d, cfg.agent_hidden, steps, cfg.rnn_kernel)
        c_att = d * (2 if self.perception else 1)  # f'_i = [f_i; a_i]
        self.attention = ATTENTION.build(cfg.attention, c_att, cfg.attention_hidden)
        self.bottleneck = cfg.bottleneck != "none"
        if self.bottleneck:
            pe = POSENC.build(cfg.posenc, d)
            self.register_buffer("basis", fourier_basis(grid.h, grid.w, pe) if pe else torch.zeros(0, grid.h, grid.w),
                                 persistent=False)
            self.g = nn.Sequential(nn.Conv2d(c_att + pe, cfg.attention_hidden, 1), nn.ReLU(inplace=True),
                                   nn.Conv2d(cfg.attention_hidden, cfg.z_dim, 1))  # g_MLP per location
            self.dense_features = FeatureNet(len(channels["dense"]), fn)  # F_S
            c_ctx = d + cfg.z_dim
        else:
            c_ctx = c_att
        self.agent = AgentRNN(c_ctx, cfg.agent_hidden, steps, cfg.rnn_kernel)

    def forward(self, inputs: torch.Tensor) -> DriverOutput:
        x = inputs.float() / 255.0 if inputs.dtype == torch.uint8 else inputs
        f = self.features(x[:, self.idx_bottleneck])  # (B, d, h, w)
        alpha_o = object_logits = None
        if self.perception:
            f_o = self.object_features(x[:, self.idx_objects])
            alpha_o = self.object_attention(f_o)
            a_o = attend(alpha_o, f_o)
            object_logits = self.perception_rnn(a_o)
            f = torch.cat([f, a_o], 1)  # (B, 2d, h, w)
        alpha = self.attention(f) if self.attention is not None else None
        if self.bottleneck:
            ctx = torch.cat([self.dense_features(x[:, self.idx_dense]), self._z(f, alpha)], 1)
        elif alpha is not None:
            ctx = attend(alpha, f)
        else:
            ctx = f
        raw = self.agent(ctx)  # (B, K, 6, h, w)
        return self._decode(raw, alpha, alpha_o, object_logits)

    def _z(self, f: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        """z = sum_i g([a_i; v_i]) (paper eq. 2), mean, or sum_i alpha_i g([f_i; v_i]); tiled onto the grid."""
        b, _, h, w = f.shape
        inp = f if self.cfg.pooling == "weighted" else attend(alpha, f)
        if self.basis.shape[0]:
            inp = torch.cat([inp, self.basis.expand(b, -1, -1, -1)], 1)
        g = self.g(inp)  # (B, z, h, w)
        if self.cfg.pooling == "weighted":
            z = (g * alpha.unsqueeze(1)).sum((2, 3))
        else:
            z = g.sum((2, 3)) / (h * w if self.cfg.pooling == "mean" else 1)
        return z[:, :, None, None].expand(-1, -1, h, w)  # (B, z, h, w)

    def _decode(self, raw, alpha, alpha_o, object_logits) -> DriverOutput:
        b, k, _, h, w = raw.shape
        logits, offset = raw[:, :, 0], torch.tanh(raw[:, :, 1:3]) * 0.5
        heading, speed, box = raw[:, :, 3], raw[:, :, 4], raw[:, :, 5]
        idx = logits.flatten(2).argmax(-1)  # (B, K)
        off = offset.flatten(3).gather(3, idx[:, :, None, None].expand(-1, -1, 2, 1))[..., 0]  # (B, K, 2)
        return DriverOutput(
            waypoint_logits=logits, offset=offset, heading=heading, speed=speed, box_logits=box,
            waypoints=self.grid.to_metres(idx, off),
            headings=heading.flatten(2).gather(2, idx[..., None])[..., 0],
            speeds=speed.flatten(2).gather(2, idx[..., None])[..., 0],
            attention=alpha, object_attention=alpha_o, object_logits=object_logits)
