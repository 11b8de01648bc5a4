"""The causes in closed loop, which no open-loop score can show: where a model's attention lies while it drives,
and the same drive again without its cause (the paper's Fig. 9A as a driving test).

- **Attention over a drive**: at every step where something binds the expert in the simulated state (its
  braking, yielding or nudging: the decision time), the attention's mass on that cause's footprint and whether
  its peak lies on it. Per drive: the mean mass and the share of the decision time with the peak on the cause.
- **Counterfactual drive**: a scene whose cause at t = 0 can be removed (a vehicle, a parked car, a pedestrian,
  an oncoming car) or changed (a red light held green) is driven again without it, its history up to t = 0 kept
  as it happened. Does the model now go on where it stopped, and does its attention leave the element?
"""

from __future__ import annotations

import cv2
import numpy as np

from ablate.drive.rollout import Drive
from ablate.raster.render import SHIFT, _fixed, ego_matrix
from ablate.world.scene import Scene
from ablate.world.spec import ScenarioSpec

REMOVABLE = ("vehicle", "parked_car", "pedestrian", "oncoming_vehicle", "traffic_light")
STOPPED_MPS = 0.1
PROCEEDS_M = 2.0  # a counterfactual drive "goes on" when it gets this much further than the original


def cause_cells(view: Scene, polygons, raster, stride: int) -> np.ndarray:
    """(h, w) each attention cell's coverage by world polygons, in the view's ego frame."""
    n = raster.size_px
    img = np.zeros((n, n), np.uint8)
    m = ego_matrix(view.ego_pose, raster)
    for poly in polygons:
        cv2.fillPoly(img, [_fixed(m, poly)], 255, cv2.LINE_AA, SHIFT)
    h = n // stride
    return img[: h * stride, : h * stride].reshape(h, stride, h, stride).mean((1, 3)) / 255.0


def scores(att: np.ndarray, cover: np.ndarray) -> tuple[float, float, float]:
    """(mass, lift, hit) of attention `att` (h, w) on cells covered by `cover` (as `metrics.cause_scores`)."""
    share = float(cover.mean())
    if share <= 0:
        return float("nan"), float("nan"), float("nan")
    mass = float((att * cover).sum())
    return mass, mass / share, float(cover.flat[int(att.argmax())] > 0)


class AttentionOverDrive:
    """A `rollout.run` step hook: per drive and decision step, the attention on what binds the expert now; and
    every drive's attention at t = 0 (for the counterfactuals)."""

    def __init__(self, raster, stride: int) -> None:
        self.raster, self.stride = raster, stride
        self.steps: list[dict] = []  # seed, kind, t, causes, mass, lift, hit
        self.first: dict[tuple[int, str], np.ndarray] = {}

    def __call__(self, drives: list[Drive], policy) -> None:
        for d, att in zip(drives, getattr(policy, "attention", [])):
            if att is None:
                continue
            step = d.step - 1  # the step just planned and driven
            if step == d.now:
                self.first[d.spec.seed, d.spec.kind] = att
            bound = d.binding[-1]
            if not bound:
                continue  # a free road: not decision time
            view = Scene(d.spec, d.cfg, d.result, step, 0.0)
            cover = cause_cells(view, [p for k, oid in bound for p in view.footprint(k, oid)], self.raster, self.stride)
            mass, lift, hit = scores(att, cover)
            self.steps.append({"seed": d.spec.seed, "kind": d.spec.kind, "t": round((step - d.now) * d.dt, 3),
                               "causes": "+".join(sorted({k for k, _ in bound})), "mass": mass, "lift": lift, "hit": hit})

    def metrics(self) -> dict[str, float]:
        """Per drive, then the mean over drives with decision time: mass on the cause, share of the time on it."""
        per: dict[tuple[int, str], list[dict]] = {}
        for r in self.steps:
            if np.isfinite(r["mass"]):
                per.setdefault((r["seed"], r["kind"]), []).append(r)
        if not per:
            return {}
        mass = [np.mean([r["mass"] for r in rs]) for rs in per.values()]
        on = [np.mean([r["hit"] for r in rs]) for rs in per.values()]
        return {"closed_loop.attention_cause_mass": float(np.mean(mass)),
                "closed_loop.attention_on_cause_frac": float(np.mean(on)),
                "closed_loop.attention_drives": float(len(per))}


def removable(reference: Drive) -> tuple[str, int] | None:
    """The expert's first cause at t = 0 that a counterfactual can take away (kind, object id), or None."""
    for kind, oid in reference.binding[reference.now]:
        if kind in REMOVABLE:
            return kind, oid
    return None


def without(spec: ScenarioSpec, kind: str, oid: int) -> ScenarioSpec:
    if kind == "traffic_light":
        return spec.with_light("green", set(spec.ego.route))
    return spec.without([oid])


def counterfactual_metrics(base: list[Drive], cf: list[Drive], removed: list[tuple[str, int]], refs: list[Drive],
                           hook_base: AttentionOverDrive | None, hook_cf: AttentionOverDrive | None,
                           raster, stride: int) -> dict[str, float]:
    """Did the model go on without the cause where it had stopped, and did its attention leave the element?"""
    gain, proceeds, left = [], [], []
    for b, c, (kind, oid), r in zip(base, cf, removed, refs):
        sb = b.ego.path.project(b.tracks[0, [b.now, b.step], :2])[0]
        sc = c.ego.path.project(c.tracks[0, [c.now, c.step], :2])[0]
        gain.append(float((sc[1] - sc[0]) - (sb[1] - sb[0])))
        if (b.tracks[0, b.now : b.step + 1, 3] < STOPPED_MPS).any():
            proceeds.append(float(gain[-1] >= PROCEEDS_M))
        key = (b.spec.seed, b.spec.kind)
        if hook_base is not None and hook_cf is not None and key in hook_base.first and key in hook_cf.first:
            view = Scene(r.spec, r.cfg, r.result, r.now, 0.0)
            cover = cause_cells(view, view.footprint(kind, oid), raster, stride)
            m0, _, _ = scores(hook_base.first[key], cover)
            m1, _, _ = scores(hook_cf.first[key], cover)
            if np.isfinite(m0) and np.isfinite(m1):
                left.append(m0 - m1)
    out = {"closed_loop.cf_scenes": float(len(base))}
    if gain:
        out["closed_loop.cf_progress_gain_m"] = float(np.mean(gain))
    if proceeds:
        out["closed_loop.cf_proceeds"] = float(np.mean(proceeds))
        out["closed_loop.cf_stopped_scenes"] = float(len(proceeds))
    if left:
        out["closed_loop.cf_attention_left"] = float(np.mean(left))
    return out
