"""The interpretability pass of one trained model: the pictures of the paper's Figs. 2, 5, 8 and 9 and the
counterfactual scores, written to a folder (the caller logs it to the run).

    panel/          one overlay per panel scene (the same seeded scenes for every variant), + "-objects"
    gallery.png     the panel side by side;  gallery_objects.png  the object branch's attention
    histogram.png   attention weights over the test split (l * alpha: 1 = uniform)
    episode-*.png/.gif  attention along a drive (Fig. 8)
    counterfactual.png  pairs: the scene and the scene without its cause (Fig. 9A), + counterfactual/ tiles
    failures.png    test scenes where attention misses the cause or ADE is worst (Fig. 9B), + failures/ tiles
    *.json          what every picture shows, with its numbers
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from ablate import metrics
from ablate.interpret import maps
from ablate.interpret.config import InterpretConfig
from ablate.models.driver import Driver
from ablate.raster import RasterConfig, Renderer, composite, ego_matrix, target_names
from ablate.world import WorldConfig, episode, generate
from ablate.world.scene import Scene

EXPERT_RGB, MODEL_RGB = (60, 220, 60), (255, 70, 70)
REMOVABLE = ("vehicle", "parked_car", "pedestrian", "oncoming_vehicle")  # removed by id; traffic lights turn green
EPISODE_KINDS = ("traffic_light", "lead_vehicle", "crosswalk", "stop_sign", "parked_cars", "unprotected_turn")


@dataclass
class Sample:
    """One model input and what the pictures need of it."""

    inputs: np.ndarray  # (C, H, W) uint8
    cause: np.ndarray  # (H, W) bool, every cause
    expert: np.ndarray  # (K, 2) ego-frame metres
    caption: list[str]


@torch.no_grad()
def forward(model: Driver, inputs: np.ndarray, batch: int = 32) -> dict[str, np.ndarray]:
    """Attention maps and decoded waypoints for (N, C, H, W) uint8 inputs."""
    model.eval()
    out: dict[str, list[np.ndarray]] = {"attention": [], "object_attention": [], "waypoints": []}
    for i in range(0, len(inputs), batch):
        o = model(torch.from_numpy(np.array(inputs[i : i + batch])))  # a writable copy of a memory-map slice
        for k in out:
            v = getattr(o, k)
            if v is not None:
                out[k].append(v.float().numpy())
    return {k: np.concatenate(v) for k, v in out.items() if v}


class Painter:
    """Turns inputs + maps into labelled tiles at one raster's scale."""

    def __init__(self, raster: RasterConfig, stride: int, tile_px: int) -> None:
        self.raster, self.stride, self.tile_px = raster, stride, tile_px

    def pixels(self, xy: np.ndarray) -> np.ndarray:
        """Ego-frame metres (K, 2) -> input pixels (column, row)."""
        n, r = self.raster.size_px, self.raster
        return np.stack([n / 2 - xy[:, 1] / r.m_per_px, n * r.ego_ahead_frac - xy[:, 0] / r.m_per_px], -1)

    def tile(self, s: Sample, alpha: np.ndarray, predicted: np.ndarray | None = None, extra: list[str] = ()) -> np.ndarray:
        img = maps.overlay(composite(s.inputs), alpha, self.stride, s.cause, self.tile_px)
        maps.draw_path(img, self.pixels(s.expert), EXPERT_RGB, self.raster.size_px)
        if predicted is not None:
            maps.draw_path(img, self.pixels(predicted), MODEL_RGB, self.raster.size_px)
        return maps.label(img, s.caption + list(extra))


def scene_sample(scene: Scene, raster: RasterConfig, caption: list[str], renderer: Renderer | None = None,
                 index: int | None = None) -> Sample:
    r = (renderer or Renderer(scene, raster)).render(index)
    names = target_names(scene.cfg.future_steps)
    return Sample(r.inputs, r.targets[names.index("cause")] > 127, r.ego_future[:, :2].copy(), caption)


def cell_scores(alpha: np.ndarray, cause: np.ndarray, stride: int) -> dict[str, float]:
    """metrics.cause_scores for one map against a pixel mask (pooled to the grid as the losses pool it)."""
    c = torch.from_numpy(cause.astype(np.float32))[None, None]
    cov = torch.nn.functional.avg_pool2d(c, stride)[:, 0] if stride > 1 else c[:, 0]
    return {k: float(v[0]) for k, v in metrics.cause_scores(torch.from_numpy(alpha)[None], cov).items()}


def footprint(scene: Scene, raster: RasterConfig, polygons) -> np.ndarray:
    """World polygons -> an (H, W) bool mask of the scene's current frame."""
    m = ego_matrix(scene.ego_pose, raster)
    mask = np.zeros((raster.size_px, raster.size_px), np.uint8)
    for p in polygons:
        cv2.fillPoly(mask, [np.round(p @ m[:2, :2].T + m[:2, 2]).astype(np.int32)], 1)
    return mask.astype(bool)


def _json(path: Path, obj) -> None:
    path.write_text(json.dumps(obj, indent=1, default=float))


def panel(model: Driver, world: WorldConfig, raster: RasterConfig, cfg: InterpretConfig, paint: Painter,
          out: Path) -> list[dict]:
    """The fixed panel: per_kind seeded scenes of every configured kind, the same for every variant."""
    (out / "panel").mkdir(parents=True, exist_ok=True)
    samples, rows = [], []
    for j in range(cfg.per_kind):
        for i, kind in enumerate(world.kinds):
            sc = generate(cfg.panel_seed + 100 * j + i, world, kind)
            causes = sorted({c.kind for c in sc.causes})
            samples.append(scene_sample(sc, raster, [f"{kind} / {sc.mode}", f"seed {sc.seed}: {', '.join(causes)}"]))
            rows.append({"seed": sc.seed, "kind": kind, "mode": sc.mode, "causes": causes})
    res = forward(model, np.stack([s.inputs for s in samples]))
    tiles, object_tiles = [], []
    for k, (s, row) in enumerate(zip(samples, rows)):
        a = res["attention"][k]
        sc = cell_scores(a, s.cause, paint.stride)
        ade = float(np.linalg.norm(res["waypoints"][k] - s.expert, axis=-1).mean())
        tiles.append(paint.tile(s, a, res["waypoints"][k], [f"lift {sc['cause_lift']:.2f}  ADE {ade:.2f} m"]))
        row.update(sc, ade=ade, file=f"panel/{k:02d}-{row['kind']}.png")
        maps.write_png(out / row["file"], tiles[-1])
        if "object_attention" in res:
            ao = res["object_attention"][k]
            so = cell_scores(ao, s.cause, paint.stride)
            object_tiles.append(paint.tile(s, ao, None, [f"object branch  lift {so['cause_lift']:.2f}"]))
            row["object_file"] = f"panel/{k:02d}-{row['kind']}-objects.png"
            row.update({f"object_{n}": v for n, v in so.items()})
            maps.write_png(out / row["object_file"], object_tiles[-1])
    cols = len(world.kinds)
    maps.write_png(out / "gallery.png", maps.grid(tiles, cols))
    if object_tiles:
        maps.write_png(out / "gallery_objects.png", maps.grid(object_tiles, cols))
    _json(out / "panel.json", rows)
    return rows


def episodes(model: Driver, world: WorldConfig, raster: RasterConfig, cfg: InterpretConfig, paint: Painter,
             out: Path) -> list[dict]:
    """Attention along drives (the paper's Fig. 8): a strip of every strip_every-th frame and a GIF of all."""
    from PIL import Image

    kinds = [k for k in EPISODE_KINDS if k in world.kinds] or list(world.kinds)
    rows = []
    for e in range(cfg.episodes):
        kind = kinds[e % len(kinds)]
        sc = episode(cfg.panel_seed + 50 + e, world, cfg.episode_s, kind)
        frames = list(sc.frames)
        rend = Renderer(sc, raster, frames)
        samples = [scene_sample(sc, raster, [f"t = {sc.sim.times[f]:+.1f} s"], rend, f) for f in frames]
        res = forward(model, np.stack([s.inputs for s in samples]))
        tiles = [paint.tile(s, res["attention"][k], res["waypoints"][k]) for k, s in enumerate(samples)]
        name = f"episode-{e:02d}-{kind}"
        strip = tiles[:: cfg.strip_every]
        maps.write_png(out / f"{name}.png", maps.label(maps.grid(strip, len(strip)), [f"{kind} / {sc.mode}, seed {sc.seed}"]))
        Image.fromarray(tiles[0]).save(out / f"{name}.gif", save_all=True, append_images=[Image.fromarray(t) for t in tiles[1:]],
                                       duration=int(world.dt_s * 1000), loop=0)
        ent = [float(metrics.entropy(torch.from_numpy(res["attention"][k])[None])[1]) for k in range(len(frames))]
        rows.append({"seed": sc.seed, "kind": kind, "mode": sc.mode, "png": f"{name}.png", "gif": f"{name}.gif",
                     "frames": len(frames), "entropy_norm": ent})
    _json(out / "episodes.json", rows)
    return rows


def _change(meta: dict) -> tuple[dict, str] | None:
    """The counterfactual a test scene gets: its first removable cause removed, or its red light turned green."""
    for c in meta["causes"]:
        if c["kind"] in REMOVABLE:
            return {"remove": [c["object_id"]]}, f"without {c['kind'].replace('_', ' ')} {c['object_id']}"
        if c["kind"] == "traffic_light":
            return {"light": "green"}, f"light {c['object_id']} green"
    return None
