"""The one place that maps configuration to modules."""

from __future__ import annotations

from ablate.models.config import ModelConfig
from ablate.models.driver import Driver
from ablate.models.grid import Grid
from ablate.raster import RasterConfig, channel_names
from ablate.world import WorldConfig


def _group(raster: RasterConfig, name: str, past: int) -> list[int]:
    if name == "all":
        return list(range(len(channel_names(past))))
    if name not in raster.groups:
        raise ValueError(f"channel group {name!r} is not defined; raster.groups has {', '.join(raster.groups)} (or use 'all')")
    return raster.indices(name, past)


def check_compatible(model: ModelConfig, raster: RasterConfig, past: int = 5) -> dict[str, list[int]]:
    """The channel indices each branch reads; raises if the raster cannot give what the model needs."""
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
    fn = model.feature_net
    channels = check_compatible(model, raster, world.past_frames)
    grid = Grid(raster.size_px, raster.m_per_px, raster.ego_ahead_frac, fn.stride)
    return Driver(model, channels, grid, world.future_steps, world.dt_s)
