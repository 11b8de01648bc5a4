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

from ablate.models import decode
from ablate.models.bottleneck import Bottleneck
from ablate.models.config import ModelConfig
from ablate.models.grid import Grid, around
from ablate.nn.attention import attend


@dataclass
class DriverOutput:
    """The same fields in training and evaluation; None where the variant has no such part."""

    waypoint_logits: torch.Tensor  # (B, K, h, w); softmax over h*w is the waypoint heatmap
    offset: torch.Tensor  # (B, K, 2, h, w) offset (column, row) from each cell's centre, in cells
    heading: torch.Tensor  # (B, K, h, w) radians, ego frame
    speed: torch.Tensor  # (B, K, h, w) m/s
    box_logits: torch.Tensor  # (B, K, h, w) ego box heatmap logits
    waypoints: torch.Tensor  # (B, K, 2) decoded: argmax cell + its offset, ego-frame metres
    soft_waypoints: torch.Tensor  # (B, K, 2) soft-argmax: the heatmap's mean of cell centre + offset (differentiable)
    headings: torch.Tensor  # (B, K) at the argmax cell
    speeds: torch.Tensor  # (B, K)
    attention: torch.Tensor | None  # (B, h, w) the bottleneck's (or B's) attention, sums to 1
    object_attention: torch.Tensor | None  # (B, h, w) the object branch's attention
    object_logits: torch.Tensor | None  # (B, K, h, w) PerceptionRNN's other-agent box heatmaps
    offset_reach: int = 0  # model.offset_reach: the cells within this many of the waypoint's own point at it too


class Perception(nn.Module):
    """The object branch of D-F: F_O = FeatureNet(O), alpha_O = att(F_O), A_O = alpha_O . F_O -> PerceptionRNN."""

    def __init__(self, features: nn.Module, attention: nn.Module, rnn: nn.Module) -> None:
        super().__init__()
        self.object_features, self.object_attention, self.perception_rnn = features, attention, rnn

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return perceive(self.object_features, self.object_attention, self.perception_rnn, x)


def perceive(features: nn.Module, attention: nn.Module, rnn: nn.Module, x: torch.Tensor):
    """x (B, |O|, H, W) -> A_O (B, d, h, w), alpha_O (B, h, w), PerceptionRNN's box logits (B, K, h, w)."""
    f_o = features(x)
    alpha_o = attention(f_o)
    a_o = attend(alpha_o, f_o)
    return a_o, alpha_o, rnn(a_o)


class Driver(nn.Module):
    """Built parts wired as the paper's Fig. 1 (`ablate.models.build` makes them from the config):
    features F_I; optionally perception (the object branch), attention and the bottleneck; AgentRNN."""

    SPEED_SCALE_MPS = 20.0  # the ego-speed plane holds v / 20 m/s (the speed limits reach 15 m/s)
    EGO_SPEED_PLANES = {"none": 0, "plane": 1, "cv_prior": 2}  # AgentRNN's extra state planes per model.ego_speed

    def __init__(self, cfg: ModelConfig, channels: dict[str, list[int]], grid: Grid, steps: int, dt: float, *,
                 features: nn.Module, agent: nn.Module, attention: nn.Module | None = None,
                 bottleneck: Bottleneck | None = None, perception: Perception | None = None) -> None:
        super().__init__()
        self.cfg, self.grid, self.steps, self.dt = cfg, grid, steps, dt
        self.offset_range = cfg.offset_reach + 0.5  # |offset| in cells: a cell's own half, plus its reach
        for name, idx in channels.items():
            self.register_buffer(f"idx_{name}", torch.tensor(idx, dtype=torch.long), persistent=False)
        self.features = features  # F_I
        self.perception = perception is not None
        if perception is not None:  # its parts keep their names in the state dict: object_features, ...
            self.object_features = perception.object_features
            self.object_attention = perception.object_attention
            self.perception_rnn = perception.perception_rnn
        self.attention, self.bottleneck = attention, bottleneck
        if cfg.ego_speed == "cv_prior":
            self.prior_gain = nn.Parameter(torch.ones(()))  # the prior's weight in the logits, learnt
        self.agent = agent

    def forward(self, inputs: torch.Tensor, speed: torch.Tensor | None = None) -> DriverOutput:
        """inputs (B, C, H, W) rasters; speed (B,) the ego's current speed in m/s (needed when
        model.ego_speed is not none: the rasters show it only through the past poses)."""
        x = inputs.float() / 255.0 if inputs.dtype == torch.uint8 else inputs
        f = self.features(x[:, self.idx_bottleneck])  # (B, d, h, w)
        alpha_o = object_logits = None
        if self.perception:
            a_o, alpha_o, object_logits = perceive(self.object_features, self.object_attention, self.perception_rnn,
                                                   x[:, self.idx_objects])
            f = torch.cat([f, a_o], 1)  # (B, 2d, h, w)
        alpha = self.attention(f) if self.attention is not None else None
        if self.bottleneck is not None:
            ctx = self.bottleneck(f, alpha, x[:, self.idx_dense])  # [F_S; tile(z)]
        elif alpha is not None:
            ctx = attend(alpha, f)
        else:
            ctx = f
        extra, bias, cv = self._speed_planes(speed, ctx)
        raw = self.agent(ctx, extra, bias)  # (B, K, 6, h, w)
        return self._decode(raw, alpha, alpha_o, object_logits, cv)

    def _speed_planes(self, speed: torch.Tensor | None, ctx: torch.Tensor):
        """The ego's speed for AgentRNN (a deviation from ChauffeurNet, which gives it only as past poses):
        `plane` adds v / 20 m/s as a state plane; `cv_prior` also adds, per step k, where constant velocity
        would be (a Gaussian of one cell around (v k dt, 0)) as a plane and, scaled by a learnt gain, as a
        bias of step k's waypoint logits, and makes the offsets at constant velocity's cell (and at the cells within
        model.offset_reach of it) residuals to its exact position: the model starts at constant velocity and learns
        the change.
        -> (state planes (B, K, c, h, w), logit bias (B, K, h, w), constant velocity's (cell, offset)), None where unused."""
        if self.cfg.ego_speed == "none":
            return None, None, None
        if speed is None:
            raise ValueError(f"model.ego_speed={self.cfg.ego_speed} needs the ego's current speed: call the model "
                             "with speed=batch['ego_past'][:, -1, 3]")
        b, _, h, w = ctx.shape
        v = speed.to(ctx.dtype).reshape(b, 1, 1, 1, 1)
        plane = (v / self.SPEED_SCALE_MPS).expand(b, self.steps, 1, h, w)
        if self.cfg.ego_speed == "plane":
            return plane, None, None
        t = torch.arange(1, self.steps + 1, dtype=ctx.dtype, device=ctx.device) * self.dt
        cv = torch.stack([speed.to(ctx.dtype)[:, None] * t, torch.zeros(b, self.steps, dtype=ctx.dtype, device=ctx.device)], -1)
        fc, fr = self.grid.to_grid(cv)  # (B, K) continuous cell coordinates
        cols = torch.arange(w, dtype=ctx.dtype, device=ctx.device) + 0.5
        rows = torch.arange(h, dtype=ctx.dtype, device=ctx.device) + 0.5
        d2 = (rows[None, None, :, None] - fr[..., None, None]) ** 2 + (cols[None, None, None, :] - fc[..., None, None]) ** 2
        log_prior = -0.5 * d2  # (B, K, h, w): a Gaussian of sigma one cell, in log space
        return torch.cat([plane, log_prior.exp().unsqueeze(2)], 2), self.prior_gain * log_prior, self.grid.to_cells(cv)

    def _decode(self, raw, alpha, alpha_o, object_logits, cv=None) -> DriverOutput:
        h, w = raw.shape[-2:]
        logits, offset = raw[:, :, 0], torch.tanh(raw[:, :, 1:3]) * self.offset_range
        if cv is not None:  # near constant velocity's cell the offsets are residuals to its exact position
            cell, cv_off = cv
            offset = offset + around(cell, cv_off, self.cfg.offset_reach, h, w)[0]  # (B, K, 2, h, w)
        heading, speed, box = raw[:, :, 3], raw[:, :, 4], raw[:, :, 5]
        idx = logits.flatten(2).argmax(-1)  # (B, K)
        return DriverOutput(
            waypoint_logits=logits, offset=offset, heading=heading, speed=speed, box_logits=box,
            waypoints=decode.argmax(logits, offset, self.grid),
            soft_waypoints=decode.soft_argmax(logits, offset, self.grid),
            headings=heading.flatten(2).gather(2, idx[..., None])[..., 0],
            speeds=speed.flatten(2).gather(2, idx[..., None])[..., 0],
            attention=alpha, object_attention=alpha_o, object_logits=object_logits, offset_reach=self.cfg.offset_reach)
