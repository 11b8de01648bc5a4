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
from pathlib import Path

import numpy as np
import torch

from ablate import metrics
from ablate.interpret import maps
from ablate.interpret.scenes import Group, Sample
from ablate.models.driver import Driver
from ablate.raster import RasterConfig, composite
from ablate.raster.frame import to_px

EXPERT_RGB, MODEL_RGB = (60, 220, 60), (255, 70, 70)


@torch.no_grad()
def forward(model: Driver, inputs: np.ndarray, speeds: np.ndarray, batch: int = 32) -> dict[str, np.ndarray]:
    """Attention maps and decoded waypoints for (N, C, H, W) uint8 inputs and the ego's (N,) speeds (m/s)."""
    model.eval()
    out: dict[str, list[np.ndarray]] = {"attention": [], "object_attention": [], "waypoints": []}
    for i in range(0, len(inputs), batch):
        o = model(torch.from_numpy(np.array(inputs[i : i + batch])),  # a writable copy of a memory-map slice
                  torch.from_numpy(np.array(speeds[i : i + batch], np.float32)))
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
        r = self.raster
        return np.stack(to_px(xy[:, 0], xy[:, 1], r.size_px, r.m_per_px, r.ego_ahead_frac), -1)

    def tile(self, s: Sample, alpha: np.ndarray, predicted: np.ndarray | None = None, extra: tuple[str, ...] | list[str] = ()) -> np.ndarray:
        img = maps.overlay(composite(s.inputs), alpha, self.stride, s.cause, self.tile_px)
        maps.draw_path(img, self.pixels(s.expert), EXPERT_RGB, self.raster.size_px)
        if predicted is not None:
            maps.draw_path(img, self.pixels(predicted), MODEL_RGB, self.raster.size_px)
        return maps.label(img, s.caption + list(extra))


def batch_scores(alpha: np.ndarray, cause: np.ndarray, stride: int) -> dict[str, np.ndarray]:
    """metrics.cause_scores for maps (N, h, w) against pixel masks (N, H, W), pooled to the grid as the losses pool them."""
    c = torch.from_numpy(cause.astype(np.float32))[:, None]
    cov = torch.nn.functional.avg_pool2d(c, stride)[:, 0] if stride > 1 else c[:, 0]
    return {k: v.numpy() for k, v in metrics.cause_scores(torch.from_numpy(alpha), cov).items()}


def cell_scores(alpha: np.ndarray, cause: np.ndarray, stride: int) -> dict[str, float]:
    """batch_scores of one map (h, w) against one mask (H, W)."""
    return {k: float(v[0]) for k, v in batch_scores(alpha[None], cause[None], stride).items()}


def write_json(path: Path, obj) -> None:
    path.write_text(json.dumps(obj, indent=1, default=float))


def panel(model: Driver, g: Group, cols: int, paint: Painter, out: Path) -> list[dict]:
    """The fixed panel's overlays, one file each, and the galleries."""
    (out / "panel").mkdir(parents=True, exist_ok=True)
    res = forward(model, g.inputs, g.speeds)
    tiles, object_tiles, rows = [], [], [dict(r) for r in g.rows]
    for k, (s, row) in enumerate(zip(g.samples, rows)):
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
    maps.write_png(out / "gallery.png", maps.grid(tiles, cols))
    if object_tiles:
        maps.write_png(out / "gallery_objects.png", maps.grid(object_tiles, cols))
    write_json(out / "panel.json", rows)
    return rows


def episodes(model: Driver, drives: list[Group], strip_every: int, dt_s: float, paint: Painter, out: Path) -> list[dict]:
    """Attention along drives (the paper's Fig. 8): a strip of every strip_every-th frame and a GIF of all."""
    from PIL import Image

    rows = []
    for e, g in enumerate(drives):
        row = dict(g.rows[0])
        res = forward(model, g.inputs, g.speeds)
        tiles = [paint.tile(s, res["attention"][k], res["waypoints"][k]) for k, s in enumerate(g.samples)]
        name = f"episode-{e:02d}-{row['kind']}"
        strip = tiles[::strip_every]
        title = [f"{row['kind']} / {row['mode']}, seed {row['seed']}"]
        maps.write_png(out / f"{name}.png", maps.label(maps.grid(strip, len(strip)), title))
        Image.fromarray(tiles[0]).save(out / f"{name}.gif", save_all=True, duration=int(dt_s * 1000), loop=0,
                                       append_images=[Image.fromarray(t) for t in tiles[1:]])
        ent = metrics.entropy(torch.from_numpy(res["attention"]))[1]
        row.update(png=f"{name}.png", gif=f"{name}.gif", entropy_norm=[float(x) for x in ent])
        rows.append(row)
    write_json(out / "episodes.json", rows)
    return rows
