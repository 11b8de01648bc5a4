"""docs/variance.md: what each variance-reduction lever does to the per-seed SD of two paired effects.

Every claim is a t-test across seeds, so the between-seed SD of its paired effect is the price of its answer:
halving it quarters the seeds. The levers are recipe files (conf/recipe/: `sequential_init` turns common random
numbers off, `average_last` averages the last steps' weights; `default` is the ablation's configuration), swept by
`experiment=variance`. Per lever: each effect's mean, its per-seed SD, the seeds 80 % power would need at that SD,
the part of the per-seed variance that the test scenes' sampling explains (the mean within-run variance of the
per-scene differences over the scenes: more test scenes can remove at most that part) and each variant's ADE
(a lever that costs ADE is not adopted)."""

from __future__ import annotations

import math

import numpy as np

from ablate.report.bundle import Bundle
from ablate.report.claims import Claim, _aligned, paired_effects, seeds_needed

EFFECTS = (Claim("B − A in ADE", "ade", "B", "A", "greater"), Claim("E − D in S/log l", "entropy_norm", "E", "D", "less"))
SESOI = {"ade": 0.02, "entropy_norm": 0.05}


def arm(r: dict) -> str:
    return r.get("choices", {}).get("recipe", "default")


def split(b: Bundle) -> dict[str, Bundle]:
    """One bundle per lever (the runs' recipe choice; runs from before it was tagged are the default's)."""
    out: dict[str, Bundle] = {}
    for r in b.runs:
        part = out.setdefault(arm(r), Bundle())
        part.add([r], {r["config_hash"]: b.samples[r["config_hash"]]} if r["config_hash"] in b.samples else {})
    return out


def scene_variance(runs, c: Claim, kinds) -> float:
    """The mean over seeds of var(per-scene a - b) / scenes: the per-seed effect's variance from sampling scenes."""
    out = []
    for s in sorted(set(runs.get(c.a, {})) & set(runs.get(c.b, {}))):
        xa, xb = runs[c.a][s], runs[c.b][s]
        if c.metric not in xa or c.metric not in xb:
            continue
        d = xa[c.metric].astype(float) - xb[c.metric].astype(float)[_aligned(c, s, xa, xb, "scene")]
        d = d[np.isfinite(d)]
        if len(d) > 1:
            out.append(float(d.var(ddof=1) / len(d)))
    return float(np.mean(out)) if out else float("nan")


def table(b: Bundle) -> str:
    from ablate.world import KINDS

    arms = split(b)
    order = ["default"] + sorted(set(arms) - {"default"})
    out = ["| lever | effect | seeds | mean | per-seed SD | SD / default's | seeds for 80 % (α 0.05) | scenes' share of the "
           "variance | ADE of A, B, D, E (m) |", "|---|---|---|---|---|---|---|---|---|"]
    base: dict[str, float] = {}
    for name in order:
        if name not in arms:
            continue
        runs = arms[name].by_label()
        ade = {v: np.mean([float(x["ade"].mean()) for x in runs.get(v, {}).values()]) if runs.get(v) else float("nan")
               for v in "ABDE"}
        for c in EFFECTS:
            seeds, per_seed, _ = paired_effects(runs, c, KINDS)
            if len(per_seed) < 2:
                out.append(f"| {name} | {c.claim} | {len(per_seed)} | – | – | – | – | – | – |")
                continue
            sd, mean = float(np.std(per_seed, ddof=1)), float(np.mean(per_seed))
            if name == "default":
                base[c.claim] = sd
            ratio = sd / base[c.claim] if base.get(c.claim) else float("nan")
            share = scene_variance(runs, c, KINDS) / sd**2 if sd > 0 else float("nan")
            need = seeds_needed(c, per_seed, SESOI[c.metric], 0.05)
            out.append(f"| {name} | {c.claim} | {len(seeds)} | {mean:+.4f} | {sd:.4f} | "
                       f"{'–' if math.isnan(ratio) else f'{ratio:.2f}'} | {need if need is not None else '–'} | "
                       f"{'–' if math.isnan(share) else f'{share:.2f}'} | "
                       + ", ".join("–" if math.isnan(ade[v]) else f"{ade[v]:.3f}" for v in "ABDE") + " |")
    return "\n".join(out)
