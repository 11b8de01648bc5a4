"""The scenes the interpretability pass shows, simulated and rendered once per world/raster configuration and
shared by every variant of a sweep (they are the same scenes by design): the panel, the drives, the
counterfactual pairs. Cached as one .npz (arrays) + JSON (captions, rows), written aside and renamed."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ablate.data.cache import CODE_DIGEST
from ablate.interpret.config import InterpretConfig
from ablate.raster import RasterConfig, Renderer, ego_matrix, target_names
from ablate.world import WorldConfig, episode, generate
from ablate.world.scene import Scene

REMOVABLE = ("vehicle", "parked_car", "pedestrian", "oncoming_vehicle")  # removed by id; traffic lights turn green
EPISODE_KINDS = ("traffic_light", "lead_vehicle", "crosswalk", "stop_sign", "parked_cars", "unprotected_turn")
VERSION = 2  # 2: the ego's speed
log = logging.getLogger("ablate.interpret")


@dataclass
class Sample:
    """One model input and what the pictures need of it."""

    inputs: np.ndarray  # (C, H, W) uint8
    cause: np.ndarray  # (H, W) bool, every cause
    expert: np.ndarray  # (K, 2) ego-frame metres
    caption: list[str]
    speed: float = 0.0  # the ego's current speed, m/s (models with model.ego_speed take it)


@dataclass
class Group:
    samples: list[Sample]
    rows: list[dict]  # what each picture is (panel scene, drive, pair)
    masks: list[np.ndarray] = field(default_factory=list)  # counterfactuals: the changed cause's footprint

    @property
    def inputs(self) -> np.ndarray:
        return np.stack([s.inputs for s in self.samples])

    @property
    def speeds(self) -> np.ndarray:
        return np.array([s.speed for s in self.samples], np.float32)


def scene_sample(scene: Scene, raster: RasterConfig, caption: list[str], renderer: Renderer | None = None,
                 index: int | None = None) -> Sample:
    r = (renderer or Renderer(scene, raster)).render(index)
    names = target_names(scene.cfg.future_steps)
    return Sample(r.inputs, r.targets[names.index("cause")] > 127, r.ego_future[:, :2].copy(), caption,
                  float(r.ego_past[-1, 3]))


def footprint(scene: Scene, raster: RasterConfig, polygons) -> np.ndarray:
    """World polygons -> an (H, W) bool mask of the scene's current frame."""
    m = ego_matrix(scene.ego_pose, raster)
    mask = np.zeros((raster.size_px, raster.size_px), np.uint8)
    for p in polygons:
        cv2.fillPoly(mask, [np.round(p @ m[:2, :2].T + m[:2, 2]).astype(np.int32)], 1)
    return mask.astype(bool)


def panel(world: WorldConfig, raster: RasterConfig, cfg: InterpretConfig) -> Group:
    """per_kind seeded scenes of every configured kind: seed panel_seed + 100 j + i."""
    g = Group([], [])
    for j in range(cfg.per_kind):
        for i, kind in enumerate(world.kinds):
            sc = generate(cfg.panel_seed + 100 * j + i, world, kind)
            causes = sorted({c.kind for c in sc.causes})
            g.samples.append(scene_sample(sc, raster, [f"{kind} / {sc.mode}", f"seed {sc.seed}: {', '.join(causes)}"]))
            g.rows.append({"seed": sc.seed, "kind": kind, "mode": sc.mode, "causes": causes})
    return g


def drives(world: WorldConfig, raster: RasterConfig, cfg: InterpretConfig) -> list[Group]:
    """cfg.episodes drives of episode_s seconds, every frame, kinds with something to react to first."""
    kinds = [k for k in EPISODE_KINDS if k in world.kinds] or list(world.kinds)
    out = []
    for e in range(cfg.episodes):
        kind = kinds[e % len(kinds)]
        sc = episode(cfg.panel_seed + 50 + e, world, cfg.episode_s, kind)
        frames = list(sc.frames)
        rend = Renderer(sc, raster, frames)
        samples = [scene_sample(sc, raster, [f"t = {sc.sim.times[f]:+.1f} s"], rend, f) for f in frames]
        out.append(Group(samples, [{"seed": sc.seed, "kind": kind, "mode": sc.mode, "frames": len(frames)}]))
    return out


def change_for(meta: dict) -> tuple[dict, str] | None:
    """The counterfactual a test scene gets: its first removable cause removed, or its red light turned green."""
    for c in meta["causes"]:
        if c["kind"] in REMOVABLE:
            return {"remove": [c["object_id"]]}, f"without {c['kind'].replace('_', ' ')} {c['object_id']}"
        if c["kind"] == "traffic_light":
            return {"light": "green"}, f"light {c['object_id']} green"
    return None


def pairs(world: WorldConfig, raster: RasterConfig, cfg: InterpretConfig, test_meta: list[dict]) -> Group:
    """Test scenes and their counterfactuals, two samples per pair, with the changed cause's footprint."""
    g = Group([], [])
    for meta, (change, what) in [(m, ch) for m in test_meta if (ch := change_for(m))][: cfg.counterfactuals]:
        sc = generate(meta["seed"], world)
        cf = sc.counterfactual(**change)
        head = f"{meta['kind']}, seed {meta['seed']}"
        g.samples += [scene_sample(sc, raster, [head, "as it happened"]), scene_sample(cf, raster, [head, what])]
        if "remove" in change:
            polys = list(next(c.polygons for c in sc.causes if c.object_id == change["remove"][0] and c.kind != "traffic_light"))
        else:
            polys = [p for c in sc.causes if c.kind == "traffic_light" for p in c.polygons]
        g.masks.append(footprint(sc, raster, polys))
        g.rows.append({"seed": meta["seed"], "kind": meta["kind"], "change": what})
    return g


def _key(world: WorldConfig, raster: RasterConfig, cfg: InterpretConfig, test_meta: list[dict]) -> str:
    scenes = {k: getattr(cfg, k) for k in ("panel_seed", "per_kind", "episodes", "episode_s", "counterfactuals")}
    blob = json.dumps({"world": dataclasses.asdict(world), "raster": dataclasses.asdict(raster), "scenes": scenes,
                       "test": [m["seed"] for m in test_meta], "code": CODE_DIGEST, "v": VERSION}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _save(path: Path, groups: dict[str, Group]) -> None:
    arrays: dict[str, np.ndarray] = {}
    index: dict = {}
    for name, g in groups.items():
        index[name] = {"rows": g.rows, "captions": [s.caption for s in g.samples]}
        if not g.samples:
            continue
        arrays[f"{name}.inputs"] = g.inputs
        arrays[f"{name}.cause"] = np.stack([s.cause for s in g.samples])
        arrays[f"{name}.expert"] = np.stack([s.expert for s in g.samples])
        arrays[f"{name}.speed"] = g.speeds
        if g.masks:
            arrays[f"{name}.masks"] = np.stack(g.masks)
    arrays["index"] = np.frombuffer(json.dumps(index).encode(), np.uint8)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        np.savez(f, allow_pickle=False, **arrays)
    tmp.replace(path)


def _load(path: Path) -> dict[str, Group]:
    with np.load(path, allow_pickle=False) as z:
        index = json.loads(z["index"].tobytes())
        out = {}
        for name, ix in index.items():
            samples = [Sample(i, c, e, cap, float(v)) for i, c, e, cap, v in
                       zip(z[f"{name}.inputs"], z[f"{name}.cause"], z[f"{name}.expert"], ix["captions"], z[f"{name}.speed"])] \
                if f"{name}.inputs" in z else []
            masks = list(z[f"{name}.masks"]) if f"{name}.masks" in z else []
            out[name] = Group(samples, ix["rows"], masks)
    return out


def scenes(world: WorldConfig, raster: RasterConfig, cfg: InterpretConfig, test_meta: list[dict],
           cache: Path | None) -> dict[str, Group]:
    """{'panel', 'pairs', 'drive0', 'drive1', ...}: from the cache when another variant made them already."""
    path = Path(cache) / f"scenes-{_key(world, raster, cfg, test_meta)}.npz" if cache else None
    if path is not None and path.exists():
        try:
            return _load(path)
        except (OSError, ValueError, KeyError) as err:
            log.warning("interpretability scene cache %s is unreadable (%s); rebuilding it", path, err.__class__.__name__)
    groups = {"panel": panel(world, raster, cfg), "pairs": pairs(world, raster, cfg, test_meta)}
    groups.update({f"drive{e}": g for e, g in enumerate(drives(world, raster, cfg))})
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        _save(path, groups)
    return groups
