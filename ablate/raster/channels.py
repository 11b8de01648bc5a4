"""ChauffeurNet's input channels and our targets: stable names, order, families and groups."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

PAST_FRAMES = 5
FUTURE_STEPS = 10

# (family, number of channels); frame families hold one channel per past frame, oldest first
FAMILIES: tuple[tuple[str, int | None], ...] = (
    ("roadmap", 3),  # lanes & edges, stop lines & signs, crosswalks
    ("speed_limit", 1),
    ("route", 1),
    ("ego_past", 1),
    ("ego_box", 1),
    ("lights", None),  # one per past frame
    ("objects", None),  # one per past frame
)
ROADMAP = ("roadmap_lanes", "roadmap_stops", "roadmap_crosswalks")


def channel_names(past_frames: int = PAST_FRAMES) -> tuple[str, ...]:
    names: list[str] = []
    for family, n in FAMILIES:
        if family == "roadmap":
            names += ROADMAP
        elif n is None:
            names += [f"{family}_t{k - past_frames + 1}" if k < past_frames - 1 else f"{family}_t0" for k in range(past_frames)]
        else:
            names.append(family)
    return tuple(names)


def target_names(future_steps: int = FUTURE_STEPS) -> tuple[str, ...]:
    return ("drivable", "cause") + tuple(f"ego_box_k{k}" for k in range(1, future_steps + 1)) + \
        tuple(f"objects_k{k}" for k in range(1, future_steps + 1))


CHANNELS = channel_names()
TARGETS = target_names()


def channel_indices(names: list[str], past_frames: int = PAST_FRAMES) -> list[int]:
    """Indices of channel or family names (e.g. ['roadmap', 'route', 'objects_t0'])."""
    all_names = channel_names(past_frames)
    families = {f for f, _ in FAMILIES}
    out: list[int] = []
    for name in names:
        if name in families:
            out += [i for i, n in enumerate(all_names) if n == name or n.startswith(name + "_")]
        elif name in all_names:
            out.append(all_names.index(name))
        else:
            raise ValueError(f"unknown channel {name!r}; valid: families {', '.join(sorted(families))} "
                             f"or channels {', '.join(all_names)}")
    return sorted(set(out))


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


def composite(inputs: np.ndarray) -> np.ndarray:
    """A flattened colour view: road grey, route blue, objects red, ego green, lights yellow."""
    c = {n: inputs[i].astype(np.float32) / 255 for i, n in enumerate(CHANNELS)}
    road = np.maximum(c["roadmap_lanes"], c["roadmap_crosswalks"] * 0.6)
    rgb = np.stack([road * 0.5, road * 0.5, road * 0.5], -1)
    rgb[..., 2] = np.maximum(rgb[..., 2], c["route"] * 0.45)
    rgb[..., 0] = np.maximum(rgb[..., 0], np.maximum(c["objects_t0"], c["lights_t0"]))
    rgb[..., 1] = np.maximum(rgb[..., 1], np.maximum(c["ego_box"], c["ego_past"]))
    rgb[..., 1] = np.maximum(rgb[..., 1], c["lights_t0"] * 0.8 + c["roadmap_stops"])
    return np.clip(rgb, 0, 1)
