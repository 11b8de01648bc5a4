"""The raster's configuration: the view's size, scale and placement, and the channel groups the model reads.
Composing a config loads this and the channel names, not the renderer."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from ablate.raster.channels import PAST_FRAMES, channel_indices


@dataclass
class RasterConfig:
    """Ego-centred, heading-up top-down view. The ego sits `ego_ahead_frac` of the view from the top."""
    RANGES: ClassVar[dict[str, str]] = {
        "size_px": ">= 8", "m_per_px": "> 0", "ego_ahead_frac": "(0, 1]", "line_width_m": "> 0"
    }

    size_px: int = 96
    m_per_px: float = 0.5
    ego_ahead_frac: float = 0.8  # the paper: 64 m of 80 m ahead
    line_width_m: float = 0.5
    groups: dict[str, list[str]] = field(default_factory=lambda: {
        "dense": ["roadmap", "speed_limit", "route", "ego_past", "ego_box"],  # S: the ego's own channels in S
        "objects": ["objects"],  # O
    })

    def __post_init__(self) -> None:
        if self.size_px <= 0:
            raise ValueError(f"raster.size_px must be a positive number of pixels, got {self.size_px}")
        if self.m_per_px <= 0:
            raise ValueError(f"raster.m_per_px must be positive, got {self.m_per_px}")
        if not 0.0 < self.ego_ahead_frac < 1.0:
            raise ValueError(f"raster.ego_ahead_frac must lie in (0, 1), got {self.ego_ahead_frac}")
        for group, names in self.groups.items():
            try:
                channel_indices(list(names))
            except ValueError as err:
                raise ValueError(f"raster.groups.{group}: {err}") from None

    @property
    def fov_m(self) -> float:
        return self.size_px * self.m_per_px

    @property
    def ahead_m(self) -> float:
        return self.fov_m * self.ego_ahead_frac

    def check_horizon(self, max_speed_mps: float, horizon_s: float) -> None:
        """The expert's whole future must fit in the view ahead."""
        need = max_speed_mps * horizon_s + 2.5  # + half an ego length
        if need > self.ahead_m:
            raise ValueError(
                f"the view ahead ({self.ahead_m:.1f} m = size_px {self.size_px} x m_per_px {self.m_per_px} x "
                f"ego_ahead_frac {self.ego_ahead_frac}) cannot hold the {horizon_s:.1f} s horizon at "
                f"{max_speed_mps:.1f} m/s ({need:.1f} m); raise raster.size_px or raster.m_per_px, "
                f"or lower world.speed_limit_mps")

    def indices(self, group: str, past_frames: int = PAST_FRAMES) -> list[int]:
        if group not in self.groups:
            raise ValueError(f"unknown channel group {group!r}; defined: {', '.join(self.groups)}")
        return channel_indices(list(self.groups[group]), past_frames)
