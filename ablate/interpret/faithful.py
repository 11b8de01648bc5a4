"""Whether a map explains the model, not only whether it lands on the cause.

The model-randomisation sanity check (Adebayo et al., 2018, cascading): the driver's parameter groups are
re-initialised one by one from the output side down (its direct children in reverse order of definition), and
after each the attention maps of the same test inputs are compared with the trained model's by rank correlation
(Spearman's ρ per sample, averaged; `rank_correlation`, which the report also uses for the maps of two seeds). A map that barely changes once every weight is random explains nothing about
what the model learnt: the check passes when ρ, all groups random, is below `SANITY_MAX_RHO`.
"""

from __future__ import annotations

import copy

import numpy as np
from scipy import stats

SANITY_MAX_RHO = 0.5  # all weights random, the maps must rank the cells differently than this


def rank_correlation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spearman's ρ between each pair of maps: (N, h, w) x2 -> (N,). Two constant maps rank alike (1); a
    constant map against one that is not shares no ranking (0)."""
    ra = stats.rankdata(a.reshape(len(a), -1), axis=1)
    rb = stats.rankdata(b.reshape(len(b), -1), axis=1)
    ra, rb = ra - ra.mean(1, keepdims=True), rb - rb.mean(1, keepdims=True)
    va, vb = (ra**2).sum(1), (rb**2).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = (ra * rb).sum(1) / np.sqrt(va * vb)
    return np.where((va > 0) & (vb > 0), rho, np.where((va == 0) & (vb == 0), 1.0, 0.0))


def _reinit(module) -> None:
    for m in module.modules():
        if hasattr(m, "reset_parameters"):
            m.reset_parameters()


def sanity(model, maps_of, seed: int = 0) -> dict[str, float]:
    """The cascading check. `maps_of(model)` -> the attention maps (N, h, w) of a fixed set of inputs.
    -> test.sanity_rho.<group> after each group is randomised (output side first), test.sanity_rho (all of them)
    and test.sanity_pass (1: the maps changed enough)."""
    import torch

    trained = maps_of(model)
    rand = copy.deepcopy(model)
    out: dict[str, float] = {}
    groups = [name for name, child in rand.named_children() if any(True for _ in child.parameters())]
    torch.manual_seed(seed)
    rho = float("nan")
    for name in reversed(groups):
        _reinit(getattr(rand, name))
        for p in rand.parameters(recurse=False):  # the driver's own parameters go with its last group
            if name == groups[0]:
                torch.nn.init.normal_(p)
        rho = float(rank_correlation(trained, maps_of(rand)).mean())
        out[f"test.sanity_rho.{name}"] = rho
    out["test.sanity_rho"] = rho
    out["test.sanity_pass"] = float(rho < SANITY_MAX_RHO)
    return out


# ---- deletion by re-simulation ----------------------------------------------------------------------------------
DELETION_AGENTS = ("vehicle", "parked", "pedestrian")  # what can be taken out of a scene and the scene re-simulated


def _elements(scene, raster, stride: int) -> list[tuple[int, str, np.ndarray]]:
    """(id, type, grid-cell coverage (h, w)) of every other agent whose box at the current frame is in view."""
    from ablate.interpret.scenes import footprint
    from ablate.world.geometry import box_corners

    out = []
    for k, (oid, kind) in enumerate(zip(scene.sim.ids, scene.sim.types)):
        if k == 0 or kind not in DELETION_AGENTS:
            continue
        x, y, yaw, _ = scene.sim.tracks[k, scene.index]
        mask = footprint(scene, raster, [box_corners(x, y, yaw, *scene.sim.dims[k])]).astype(np.float32)
        n = mask.shape[0] // stride
        cells = mask[: n * stride, : n * stride].reshape(n, stride, n, stride).mean((1, 3))
        if cells.any():
            out.append((int(oid), kind, cells))
    return out


def deletion(model, world, raster, seeds: list[int], stride: int, rng_seed: int = 0) -> tuple[list[dict], dict[str, float]]:
    """Deletion by re-simulation: per scene, the element under the attention's peak is taken out and the scene
    re-simulated (the history kept as it happened, so the input changes only where it was), and, as controls, a
    random other element the peak is not on, holding less of the map (of the same type where there is one), and the
    true cause where it can be removed. Scenes whose peak lies on no removable element are left out. The change of the model's plan (mean waypoint distance, m) for each.
    -> (one row per scene, test.faith_*: the mean changes, and faithfulness = attended's - control's)."""
    from ablate.interpret.artifacts import forward
    from ablate.interpret.scenes import REMOVABLE, scene_sample
    from ablate.world import generate

    rng = np.random.default_rng(rng_seed)
    rows: list[dict] = []
    for seed in seeds:
        sc = generate(seed, world)
        els = _elements(sc, raster, stride)
        if len(els) < 2:
            continue
        base = scene_sample(sc, raster, [])
        res = forward(model, base.inputs[None], np.array([base.speed], np.float32))
        alpha = res["attention"][0]
        mass = np.array([(alpha * cells).sum() for _, _, cells in els])
        peak = np.unravel_index(int(alpha.argmax()), alpha.shape)
        at_peak = np.array([cells[peak] for _, _, cells in els])
        if not at_peak.any():  # the peak is on the road, a light, nothing removable: no element to delete
            continue
        top = int(at_peak.argmax())
        others = [i for i in range(len(els)) if at_peak[i] == 0 and mass[i] < mass[top]]
        if not others:
            continue
        same = [i for i in others if els[i][1] == els[top][1]]
        control = int(rng.choice(same or others))
        cause = next((c.object_id for c in sc.causes if c.kind in REMOVABLE and c.object_id != -1), None)
        removed = {"attended": els[top][0], "control": els[control][0], **({"cause": cause} if cause is not None else {})}
        samples = [scene_sample(sc.counterfactual(remove=[oid]), raster, []) for oid in removed.values()]
        out = forward(model, np.stack([s.inputs for s in samples]), np.array([s.speed for s in samples], np.float32))
        row = {"seed": seed, "attended": removed["attended"], "attended_mass": float(mass[top]),
               "control": removed["control"], "control_mass": float(mass[control])}
        for (what, _), wp in zip(removed.items(), out["waypoints"]):
            row[f"{what}_change_m"] = float(np.linalg.norm(wp - res["waypoints"][0], axis=-1).mean())
        rows.append(row)
    if not rows:
        return rows, {}
    mean = lambda k: float(np.mean([r[k] for r in rows if k in r])) if any(k in r for r in rows) else float("nan")
    summary = {"test.faith_attended_m": mean("attended_change_m"), "test.faith_control_m": mean("control_change_m"),
               "test.faith_cause_m": mean("cause_change_m"), "test.faith_scenes": float(len(rows))}
    summary["test.faithfulness_m"] = summary["test.faith_attended_m"] - summary["test.faith_control_m"]
    return rows, summary
