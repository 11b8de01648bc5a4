"""AgentRNN and PerceptionRNN: K recurrent steps over the feature grid."""

from __future__ import annotations

import torch
from torch import nn

from ablate.nn.attention import spatial_softmax
from ablate.nn.blocks import ConvGRUCell


class AgentRNN(nn.Module):
    """p_k, B_k = AgentRNN(k, F, M_{k-1}, B_{k-1}) (paper eq. 1): each step sees the context features,
    the step index k/K, the memory M of earlier waypoint heatmaps and the previous box heatmap, and
    predicts the waypoint heatmap (softmax over h*w), a sub-pixel offset, heading, speed and box logits."""

    HEADS = 6  # waypoint logit, offset (2), heading, speed, box logit

    def __init__(self, c_ctx: int, hidden: int, steps: int, kernel: int = 1, c_extra: int = 0) -> None:
        super().__init__()
        self.steps = steps
        self.ctx = nn.Conv2d(c_ctx, hidden, 3, padding=1)  # once per forward, outside the recurrence
        self.state = nn.Conv2d(3 + c_extra, hidden, 3, padding=1)  # k/K, M_{k-1}, B_{k-1} [, the ego-speed planes]
        self.cell = ConvGRUCell(hidden, hidden, kernel)
        self.heads = nn.Conv2d(hidden, self.HEADS, 1)

    def forward(self, ctx: torch.Tensor, extra: torch.Tensor | None = None,
                bias: torch.Tensor | None = None) -> torch.Tensor:
        """ctx (B, C, h, w) -> (B, K, 6, h, w) raw head maps. extra (B, K, c_extra, h, w): per-step planes
        added to the state input; bias (B, K, h, w): added to step k's waypoint logits (a prior)."""
        b, _, h, w = ctx.shape
        c = self.ctx(ctx)
        hid = torch.zeros_like(c)
        memory = ctx.new_zeros(b, 1, h, w)
        box = ctx.new_zeros(b, 1, h, w)
        outs = []
        for k in range(self.steps):
            step = ctx.new_full((b, 1, h, w), (k + 1) / self.steps)
            state = [step, memory, box] + ([extra[:, k]] if extra is not None else [])
            hid = self.cell(torch.relu(c + self.state(torch.cat(state, 1))), hid)
            out = self.heads(hid)  # (B, 6, h, w)
            if bias is not None:
                out = torch.cat([out[:, :1] + bias[:, k : k + 1], out[:, 1:]], 1)
            memory = memory + spatial_softmax(out[:, :1]).unsqueeze(1)  # accumulate predicted waypoints
            box = torch.sigmoid(out[:, 5:6])
            outs.append(out)
        return torch.stack(outs, 1)


class PerceptionRNN(nn.Module):
    """Other agents' future box heatmaps for k = 1..K from the attended object features A_O."""

    def __init__(self, c_in: int, hidden: int, steps: int, kernel: int = 1) -> None:
        super().__init__()
        self.steps = steps
        self.inp = nn.Conv2d(c_in, hidden, 3, padding=1)
        self.state = nn.Conv2d(2, hidden, 3, padding=1)  # k/K, previous heatmap
        self.cell = ConvGRUCell(hidden, hidden, kernel)
        self.head = nn.Conv2d(hidden, 1, 1)

    def forward(self, a_o: torch.Tensor) -> torch.Tensor:
        """a_o (B, C, h, w) -> (B, K, h, w) logits."""
        b, _, h, w = a_o.shape
        x = self.inp(a_o)
        hid = torch.zeros_like(x)
        prev = a_o.new_zeros(b, 1, h, w)
        outs = []
        for k in range(self.steps):
            step = a_o.new_full((b, 1, h, w), (k + 1) / self.steps)
            hid = self.cell(torch.relu(x + self.state(torch.cat([step, prev], 1))), hid)
            logit = self.head(hid)
            prev = torch.sigmoid(logit)
            outs.append(logit[:, 0])
        return torch.stack(outs, 1)
