"""Closed-loop drives as pictures, drawn by the interpretability pass's painter: per scenario kind, the panel
scene (the same seed for every variant) driven by the model, a strip of every few steps with its attention over
the input rendered from the simulated state, the cause that binds the expert at that step outlined, the path
the ego then really drove (red) and the expert's own drive of the scene (green); the rules it broke in the title.

    drives/<kind>.png   one strip per scenario kind, and drives/<kind>.gif of the same tiles;  drives.json
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from ablate.drive.config import TRACK_STEP
from ablate.drive.rollout import Drive, Expert, ModelPolicy, run
from ablate.drive.rules import RULES, judge
from ablate.interpret import maps
from ablate.interpret.artifacts import Painter, write_json
from ablate.interpret.scenes import Sample, footprint
from ablate.raster.render import to_ego_frame
from ablate.world import KINDS
from ablate.world.config import WorldConfig
from ablate.world.scenarios import build_spec
from ablate.world.scene import Scene


class Frames:
    """A step hook that keeps, per drive, every `every`-th step's input (as the model saw it), attention and
    step index."""

    def __init__(self, every: int) -> None:
        self.every = every
        self.frames: dict[tuple[int, str], list[tuple[int, np.ndarray, np.ndarray]]] = {}

    def __call__(self, drives: list[Drive], policy: ModelPolicy) -> None:
        for d, inputs, att in zip(drives, policy.inputs, policy.attention):
            step = d.step - 1
            if att is None or (step - d.now) % self.every:
                continue
            self.frames.setdefault((d.spec.seed, d.spec.kind), []).append((step, inputs, att))


def drive_strips(policy: ModelPolicy, world: WorldConfig, raster, stride: int, panel_seed: int, horizon_s: float,
                 every: int, tile_px: int, out: Path, track_step: int = TRACK_STEP) -> list[dict]:
    specs = [build_spec(panel_seed + i, world, kind) for i, kind in enumerate(KINDS)]  # panel scene 0 of each kind
    refs = run(specs, world, Expert(), horizon_s)
    hook = Frames(every)
    drives = run(specs, world, policy, horizon_s, track_step, on_step=hook)
    paint, K = Painter(raster, stride, tile_px), world.future_steps
    (out / "drives").mkdir(parents=True, exist_ok=True)
    rows = []
    for d, r in zip(drives, refs):
        broke = [k for k, v in judge(d, r).items() if k in RULES and v]
        tiles = []
        for step, inputs, att in hook.frames.get((d.spec.seed, d.spec.kind), []):
            pose = d.tracks[0, step]
            went = to_ego_frame(pose, d.tracks[0, step + 1 : min(step + 1 + K, d.step + 1)])[:, :2]
            expert = to_ego_frame(pose, r.tracks[0, step + 1 : min(step + 1 + K, r.step + 1)])[:, :2]
            view = Scene(d.spec, d.cfg, d.result, step, 0.0)
            cause = footprint(view, raster, [p for k, oid in d.binding[step] for p in view.footprint(k, oid)])
            caption = [f"t = {(step - d.now) * d.dt:.1f} s  v = {pose[3]:.1f} m/s"]
            tiles.append(paint.tile(Sample(inputs, cause, expert, caption), att, went if len(went) else None))
        if not tiles:
            continue
        name = f"drives/{d.spec.kind}.png"
        title = [f"{policy.name} driving {d.spec.kind} / {d.spec.mode}, seed {d.spec.seed}: "
                 + (f"broke {', '.join(broke)}" if broke else "no rule broken") + (f"; ended: {d.end}" if d.end else "")]
        maps.write_png(out / name, maps.label(maps.grid(tiles, len(tiles)), title))
        gif = name.replace(".png", ".gif")
        Image.fromarray(tiles[0]).save(out / gif, save_all=True, duration=int(every * d.dt * 1000), loop=0,
                                       append_images=[Image.fromarray(t) for t in tiles[1:]])
        rows.append({"seed": d.spec.seed, "kind": d.spec.kind, "mode": d.spec.mode, "file": name, "gif": gif,
                     "broke": broke, "ended": d.end or ""})
    write_json(out / "drives.json", rows)
    return rows
