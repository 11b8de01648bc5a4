"""What the whole test split shows: the distribution of attention weights (the paper's supplement) and the
failure cases (Fig. 9B): scenes where the attention peak misses every cause, and the worst ADE."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ablate.interpret import maps  # noqa: E402
from ablate.interpret.artifacts import Painter, batch_scores, forward, write_json  # noqa: E402
from ablate.interpret.scenes import Sample  # noqa: E402
from ablate.raster import target_names  # noqa: E402

BINS = np.linspace(-4, 2, 49)  # log10(l * alpha): 0 is uniform


def scan(model, ds, stride: int, maps: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Every test sample through the model: maps, waypoints, ADE and the cause scores per sample. `maps`: the
    attention maps and waypoints of this model on `ds` where an evaluation already computed them."""
    names = target_names(model.steps)
    idx = names.index("cause")
    res = dict(maps) if maps else forward(model, ds.arrays["inputs"], ds.arrays["ego_past"][:, -1, 3])  # memory-mapped batches
    expert = np.asarray(ds.arrays["ego_future"])[..., :2]
    res["ade"] = np.linalg.norm(res["waypoints"] - expert, axis=-1).mean(-1)
    res.update(batch_scores(res["attention"], np.asarray(ds.arrays["targets"][:, idx]) > 127, stride))
    return res


def histogram(scan_res: dict[str, np.ndarray], out: Path, title: str) -> dict:
    fig, ax = plt.subplots(figsize=(4.2, 2.6))
    rows = {}
    for key, name in (("attention", "attention"), ("object_attention", "object branch")):
        if key not in scan_res:
            continue
        a = scan_res[key].reshape(len(scan_res[key]), -1)
        scaled = np.log10(np.clip(a * a.shape[1], 1e-6, None)).ravel()
        counts, _ = np.histogram(scaled, BINS)
        share = counts / max(1, counts.sum())
        ax.stairs(share, BINS, label=name, fill=key == "attention", alpha=0.6)
        rows[key] = {"counts": counts.tolist(), "below_0.1": float((scaled < -1).mean())}
    ax.axvline(0, color="k", lw=0.6, ls="--")
    ax.set_xlabel("log10(l·α)  (0 = uniform)", fontsize=7)
    ax.set_ylabel("share of cells", fontsize=7)
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "histogram.png", dpi=120)
    plt.close(fig)
    summary = {"bins_log10": BINS.tolist(), **rows}
    write_json(out / "histogram.json", summary)
    return summary


def failures(scan_res: dict[str, np.ndarray], ds, meta: list[dict], n: int, paint: Painter, out: Path) -> list[dict]:
    """n/2 misses (peak off every cause, least mass on it first), the rest the worst ADE."""
    if n == 0:
        return []
    hit, mass, ade = scan_res["cause_hit"], scan_res["cause_mass"], scan_res["ade"]
    misses = [int(i) for i in np.argsort(np.where(hit == 0, mass, np.inf)) if hit[i] == 0][: math.ceil(n / 2)]
    worst = [int(i) for i in np.argsort(-ade) if int(i) not in misses][: n - len(misses)]
    (out / "failures").mkdir(parents=True, exist_ok=True)
    rows, tiles = [], []
    names = target_names(ds.arrays["ego_future"].shape[1])
    for k, (i, why) in enumerate([(i, "attention misses the cause") for i in misses] + [(i, "worst ADE") for i in worst]):
        m = meta[i]
        s = Sample(np.asarray(ds.arrays["inputs"][i]), np.asarray(ds.arrays["targets"][i, names.index("cause")]) > 127,
                   np.asarray(ds.arrays["ego_future"][i, :, :2]), [f"{m['kind']} / {m['mode']}, seed {m['seed']}", why])
        sc = {k: float(scan_res[k][i]) for k in ("cause_mass", "cause_lift", "cause_hit")}
        tiles.append(paint.tile(s, scan_res["attention"][i], scan_res["waypoints"][i],
                                [f"mass {sc['cause_mass']:.3f}  ADE {ade[i]:.2f} m"]))
        row = {"index": i, "seed": m["seed"], "kind": m["kind"], "why": why, "ade": float(ade[i]), **sc,
               "causes": sorted({c["kind"] for c in m["causes"]}), "file": f"failures/{k:02d}.png"}
        maps.write_png(out / row["file"], tiles[-1])
        rows.append(row)
    if tiles:
        maps.write_png(out / "failures.png", maps.grid(tiles, 3))
    write_json(out / "failures.json", rows)
    return rows
