"""ChauffeurNet's input channels and our targets: stable names, order, families and groups."""

from __future__ import annotations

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
