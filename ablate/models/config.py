"""Typed model configuration. Variants A-F are presets of it in conf/variant/ (the only place they are defined,
composed by `ablate.config.load`); impossible combinations fail here. It imports no torch: the component names
(attention, pooling, positional encoding) are checked against their registries by
`ablate.models.build.check_compatible`, which `ablate-train` runs before it starts and `build_model` again."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

BOTTLENECKS = ("none", "bottleneck")
PERCEPTIONS = ("none", "rnn")
EGO_SPEEDS = ("none", "plane", "cv_prior")
NORMS = ("batch", "group")
INITS = ("component", "sequential")


def _choice(key: str, value: str, valid) -> None:
    if value not in valid:
        raise ValueError(f"model.{key}: unknown option {value!r}; valid: {', '.join(valid)}")


@dataclass
class FeatureNetConfig:
    """Convolutional encoder: a stem, one stage per halving (residual blocks), dilated context blocks
    at the output stride (the receptive field), multi-scale skips pooled to the output, d channels out."""
    RANGES: ClassVar[dict[str, str]] = {"width": ">= 1", "out_channels": ">= 1", "stride": ">= 1", "blocks": ">= 1"}

    width: int = 16  # channels after the stem; doubled per stage up to out_channels
    out_channels: int = 32  # d
    stride: int = 8  # output stride, a power of two (the paper's; conf/model/feature_net/cpu.yaml says why)
    blocks: int = 1  # residual blocks per stage
    dilations: list[int] = field(default_factory=lambda: [1, 2, 4])

    def __post_init__(self) -> None:
        if self.stride < 1 or self.stride & (self.stride - 1):
            raise ValueError(f"model.feature_net.stride must be a power of two, got {self.stride}")
        for k in ("width", "out_channels", "blocks"):
            if getattr(self, k) < 1:
                raise ValueError(f"model.feature_net.{k} must be >= 1, got {getattr(self, k)}")

    @property
    def receptive_field_px(self) -> int:
        """Receptive field of one output cell in input pixels (stem, stages, context blocks)."""
        rf, jump = 3, 1
        for _ in range(self.stride.bit_length() - 1):
            jump *= 2
            rf += 2 * 2 * jump * self.blocks
        for d in self.dilations:
            rf += 2 * 2 * d * jump
        return rf


@dataclass
class ModelConfig:
    RANGES: ClassVar[dict[str, str]] = {
        "attention_hidden": ">= 1", "z_dim": ">= 1", "agent_hidden": ">= 1", "rnn_kernel": ">= 1",
        "offset_reach": ">= 0"
    }
    feature_net: FeatureNetConfig = field(default_factory=FeatureNetConfig)
    attention: str = "none"  # none | mlp | local | atrous
    attention_hidden: int = 32
    bottleneck: str = "none"  # none | bottleneck
    z_dim: int = 32  # size of z, the bottleneck vector
    pooling: str = "mean"  # POOLING (models/bottleneck.py): mean (the paper's text), sum (eq. 2), weighted, max
    bottleneck_input: str = "all"  # channel group feeding the bottleneck's FeatureNet ("all" = every channel, I)
    dense_input: str = "dense"  # channel group of the dense branch (S)
    # component: each component's initial weights from its own stream, a function of (seed, its name): variants of
    # one seed start the parts they share from the same weights (common random numbers). sequential: one stream
    # in build order, so a component's weights depend on what was built before it (docs/variance.md compares them)
    init: str = "component"
    object_input: str = "objects"  # channel group of the object branch (O)
    posenc: str = "none"  # none | fourier
    perception: str = "none"  # none | rnn
    object_attention: str = "atrous"  # the object branch's attention (D-F), an ATTENTION kind other than none
    agent_hidden: int = 32
    rnn_kernel: int = 1  # gate convolutions of AgentRNN / PerceptionRNN; 3 costs ~3x and, with ego_speed, adds little
    ego_speed: str = "cv_prior"  # none (ChauffeurNet: speed only through the past poses) | plane | cv_prior
    offset_reach: int = 1  # cells around the waypoint's whose offsets point at it too (0: ChauffeurNet, its cell only)
    attention_norm: str = "batch"  # the atrous attention's normalisation: batch (the paper) | group

    def __post_init__(self) -> None:
        if self.rnn_kernel < 1 or self.rnn_kernel % 2 == 0:
            raise ValueError(f"model.rnn_kernel must be an odd size >= 1, got {self.rnn_kernel}")
        if self.offset_reach < 0:
            raise ValueError(f"model.offset_reach must be >= 0 (0: the waypoint's own cell only), got {self.offset_reach}")
        if isinstance(self.feature_net, dict):
            self.feature_net = FeatureNetConfig(**self.feature_net)
        if self.object_attention == "none":
            raise ValueError("model.object_attention attends over the object features of PerceptionRNN's branch: "
                             "choose an attention kind other than none (conf/model/attention/)")
        _choice("bottleneck", self.bottleneck, BOTTLENECKS)
        _choice("perception", self.perception, PERCEPTIONS)
        _choice("ego_speed", self.ego_speed, EGO_SPEEDS)
        _choice("attention_norm", self.attention_norm, NORMS)
        _choice("init", self.init, INITS)
        if self.bottleneck != "none" and self.attention == "none":
            raise ValueError("model.bottleneck needs an attention kind: set model.attention to a kind other than none "
                             "(conf/model/attention/)")
        if self.posenc != "none" and self.bottleneck == "none":
            raise ValueError("model.posenc encodes positions for the bottleneck's pooling; without a bottleneck "
                             "it has nothing to do: set model.bottleneck=bottleneck or model.posenc=none")
        if self.perception != "none" and self.bottleneck == "none":
            raise ValueError("model.perception feeds A_O into the bottleneck branch (f'_i = [f_i; a_i]): "
                             "set model.bottleneck=bottleneck or model.perception=none")
        if self.posenc == "fourier" and self.feature_net.out_channels % 4:
            raise ValueError(f"model.posenc=fourier needs model.feature_net.out_channels divisible by 4, "
                             f"got {self.feature_net.out_channels}")
        for k in ("z_dim", "agent_hidden", "attention_hidden"):
            if getattr(self, k) < 1:
                raise ValueError(f"model.{k} must be >= 1, got {getattr(self, k)}")
