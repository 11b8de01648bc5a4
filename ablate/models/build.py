"""The one place that maps configuration to modules."""

from __future__ import annotations

from ablate.models.bottleneck import POOLING, Bottleneck
from ablate.models.config import ModelConfig
from ablate.models.driver import Driver, Perception
from ablate.models.featurenet import FeatureNet
from ablate.models.grid import Grid
from ablate.models.rnn import AgentRNN, PerceptionRNN
from ablate.nn.attention import ATTENTION
from ablate.nn.posenc import POSENC
from ablate.raster import RasterConfig, channel_names
from ablate.world import WorldConfig


def _group(raster: RasterConfig, name: str, past: int) -> list[int]:
    if name == "all":
        return list(range(len(channel_names(past))))
    if name not in raster.groups:
        raise ValueError(f"channel group {name!r} is not defined; raster.groups has {', '.join(raster.groups)} (or use 'all')")
    return raster.indices(name, past)


def check_compatible(model: ModelConfig, raster: RasterConfig, past: int = 5) -> dict[str, list[int]]:
    """The channel indices each branch reads; raises if a component's name is not registered or the raster
    cannot give what the model needs."""
    for registry, key in ((ATTENTION, "attention"), (ATTENTION, "object_attention"), (POSENC, "posenc"),
                          (POOLING, "pooling")):
        try:
            registry.check(getattr(model, key))
        except ValueError as err:
            raise ValueError(f"model.{key}: {err}") from None
    fn = model.feature_net
    if raster.size_px % fn.stride:
        raise ValueError(f"model.feature_net.stride {fn.stride} does not divide raster.size_px {raster.size_px}; "
                         f"choose a stride among {[s for s in (1, 2, 4, 8, 16, 32) if raster.size_px % s == 0]}")
    channels = {"bottleneck": _group(raster, model.bottleneck_input, past)}
    if model.bottleneck != "none":
        channels["dense"] = _group(raster, model.dense_input, past)
    if model.perception != "none":
        if model.object_input not in raster.groups or not raster.groups[model.object_input]:
            raise ValueError(f"model.perception=rnn needs its object channels: define raster.groups.{model.object_input} "
                             "(e.g. [objects]) or set model.perception=none")
        channels["objects"] = _group(raster, model.object_input, past)
    return channels


def build_model(model: ModelConfig, raster: RasterConfig, world: WorldConfig) -> Driver:
    """Every part from its registry or class, in a fixed order (the order of their random initialisation)."""
    fn, steps = model.feature_net, world.future_steps
    channels = check_compatible(model, raster, world.past_frames)
    grid = Grid(raster.size_px, raster.m_per_px, raster.ego_ahead_frac, fn.stride)
    d, hidden = fn.out_channels, model.attention_hidden
    features = FeatureNet(len(channels["bottleneck"]), fn)  # F_I
    perception = None
    if model.perception != "none":
        perception = Perception(FeatureNet(len(channels["objects"]), fn),  # F_O
                                ATTENTION.build(model.object_attention, d, hidden, model.attention_norm),
                                PerceptionRNN(d, model.agent_hidden, steps, model.rnn_kernel))
    c_att = d * (2 if perception is not None else 1)  # f'_i = [f_i; a_o,i]
    attention = ATTENTION.build(model.attention, c_att, hidden, model.attention_norm)
    bottleneck = None
    if model.bottleneck != "none":
        bottleneck = Bottleneck(c_att, hidden, model.z_dim, POOLING.build(model.pooling),
                                POSENC.build(model.posenc, d, grid.h, grid.w),
                                FeatureNet(len(channels["dense"]), fn))  # F_S
    c_ctx = d + model.z_dim if bottleneck is not None else c_att
    agent = AgentRNN(c_ctx, model.agent_hidden, steps, model.rnn_kernel, Driver.EGO_SPEED_PLANES[model.ego_speed])
    return Driver(model, channels, grid, steps, world.dt_s, features=features, agent=agent, attention=attention,
                  bottleneck=bottleneck, perception=perception)
