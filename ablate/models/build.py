"""The one place that maps configuration to modules."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import TypeVar

import torch
from torch import nn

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


M = TypeVar("M", bound=nn.Module)


def component_seed(seed: int, name: str) -> int:
    """The seed of one component's initial weights: a function of (run seed, the component's name) only."""
    return int.from_bytes(hashlib.sha256(f"{seed}:{name}".encode()).digest()[:8], "little") >> 1


def seeded(seed: int | None, name: str, make: Callable[[], M]) -> M:
    """Build a component from its own random stream, so that its initial weights do not depend on which other
    components were built before it: variants of one seed share the weights of the parts they share (common
    random numbers; docs/variance.md measures what that does to the spread of paired effects). seed None: from
    the global stream, in build order (model.init=sequential)."""
    if seed is None:
        return make()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(component_seed(seed, name))
        return make()


def build_model(model: ModelConfig, raster: RasterConfig, world: WorldConfig, seed: int = 0) -> Driver:
    """Every part from its registry or class, each from its own random stream (`seeded`): the same seed gives a
    component the same initial weights in every variant that has it (where its shapes agree)."""
    fn, steps = model.feature_net, world.future_steps
    channels = check_compatible(model, raster, world.past_frames)
    stream = None if model.init == "sequential" else seed  # sequential: the global stream (seed_everything)
    grid = Grid(raster.size_px, raster.m_per_px, raster.ego_ahead_frac, fn.stride)
    d, hidden = fn.out_channels, model.attention_hidden
    features = seeded(stream, "features", lambda: FeatureNet(len(channels["bottleneck"]), fn))  # F_I
    perception = None
    if model.perception != "none":
        perception = Perception(
            seeded(stream, "object_features", lambda: FeatureNet(len(channels["objects"]), fn)),  # F_O
            seeded(stream, "object_attention",
                   lambda: ATTENTION.build(model.object_attention, d, hidden, model.attention_norm)),
            seeded(stream, "perception_rnn", lambda: PerceptionRNN(d, model.agent_hidden, steps, model.rnn_kernel)))
    c_att = d * (2 if perception is not None else 1)  # f'_i = [f_i; a_o,i]
    attention = seeded(stream, "attention", lambda: ATTENTION.build(model.attention, c_att, hidden, model.attention_norm))
    bottleneck = None
    if model.bottleneck != "none":
        dense = seeded(stream, "dense_features", lambda: FeatureNet(len(channels["dense"]), fn))  # F_S
        bottleneck = seeded(stream, "bottleneck", lambda: Bottleneck(
            c_att, hidden, model.z_dim, POOLING.build(model.pooling), POSENC.build(model.posenc, d, grid.h, grid.w),
            dense))
    c_ctx = d + model.z_dim if bottleneck is not None else c_att
    agent = seeded(stream, "agent", lambda: AgentRNN(c_ctx, model.agent_hidden, steps, model.rnn_kernel,
                                                   Driver.EGO_SPEED_PLANES[model.ego_speed]))
    return Driver(model, channels, grid, steps, world.dt_s, features=features, agent=agent, attention=attention,
                  bottleneck=bottleneck, perception=perception)
