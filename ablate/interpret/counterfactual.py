"""Counterfactual pairs (the paper's Fig. 9A, with numbers): a test scene and the same scene with its cause
removed (or its red light turned green), re-simulated by the world with the history kept as it happened, both
run through the model.

Per pair: the attention shift JSD(alpha, alpha') (base 2, 0..1), the mass that left the removed cause
(mass on its footprint before minus after), the change of the model's trajectory and of the expert's
(mean distance between the waypoints, m). The mean over pairs is logged as test.cf_*.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ablate.interpret import maps
from ablate.interpret.artifacts import Painter, cell_scores, forward, write_json
from ablate.interpret.scenes import Group
from ablate.models.driver import Driver


def _mean_dist(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b, axis=-1).mean())


def counterfactuals(model: Driver, g: Group, shown: int, paint: Painter, out: Path) -> tuple[list[dict], dict[str, float]]:
    if not g.rows:
        write_json(out / "counterfactual.json", {"pairs": [], "summary": {}})
        return [], {}
    (out / "counterfactual").mkdir(parents=True, exist_ok=True)
    samples, pairs = g.samples, [dict(r) for r in g.rows]
    res = forward(model, g.inputs, g.speeds)
    a, wp = res["attention"], res["waypoints"]
    tiles = []
    for k, (row, mask) in enumerate(zip(pairs, g.masks)):
        i, j = 2 * k, 2 * k + 1
        before, after = cell_scores(a[i], mask, paint.stride), cell_scores(a[j], mask, paint.stride)
        row.update(jsd=maps.jsd(a[i], a[j]), mass_before=before["cause_mass"], mass_after=after["cause_mass"],
                   mass_left=before["cause_mass"] - after["cause_mass"], traj_change_m=_mean_dist(wp[i], wp[j]),
                   expert_change_m=_mean_dist(samples[i].expert, samples[j].expert))
        if k < shown:
            note = [f"JSD {row['jsd']:.3f}  mass left {row['mass_left']:+.3f}", f"model moved {row['traj_change_m']:.2f} m"]
            pair = [paint.tile(samples[i], a[i], wp[i], note[:1]), paint.tile(samples[j], a[j], wp[j], note[1:])]
            row["files"] = [f"counterfactual/{k:02d}-a.png", f"counterfactual/{k:02d}-b.png"]
            for name, img in zip(row["files"], pair):
                maps.write_png(out / name, img)
            tiles += pair
    keys = ("jsd", "mass_left", "traj_change_m", "expert_change_m")
    summary = {f"test.cf_{k}": float(np.nanmean([p[k] for p in pairs])) for k in keys}
    summary["test.cf_pairs"] = float(len(pairs))
    if tiles:
        maps.write_png(out / "counterfactual.png", maps.grid(tiles, 2 * min(3, len(tiles) // 2)))
    write_json(out / "counterfactual.json", {"pairs": pairs, "summary": summary})
    return pairs, summary
