"""docs/variance.md: what each variance-reduction lever does to the per-seed SD of two paired effects.

Every claim is a t-test across seeds, so the between-seed SD of its paired effect is the price of its answer:
halving it quarters the seeds. The levers are recipe files (conf/recipe/: `sequential_init` turns common random
numbers off, `average_last` averages the last steps' weights; the bare variants are the ablation's configuration),
and the study is a claims file (conf/claims/variance.yaml: each effect under each lever) run by `ablate-decide`.
Per lever: each effect's mean, its per-seed SD, the seeds 80 % power would need at that SD, the part of the
per-seed variance that the test scenes' sampling explains (the mean within-run variance of the per-scene
differences over the scenes: more test scenes can remove at most that part) and each variant's validation ADE / CV
(the split a lever is chosen on: a lever that costs ADE there is not adopted)."""

from __future__ import annotations

import math

import numpy as np

from ablate.report.bundle import Bundle
from ablate.report.claims import Claim, ClaimsConfig, _aligned, paired_effects, seeds_needed
from ablate.report.table import label_of


def lever(label: str) -> str:
    """A row's lever: what its label changes from the variant's preset ("B · recipe=average_last" -> "average_last")."""
    _, _, rest = label.partition(" · ")
    return " ".join(p.partition("=")[2] if p.startswith("recipe=") else p for p in rest.split()) or "default"


def effect(c: Claim) -> str:
    return f"{c.a.partition(' · ')[0]} − {c.b.partition(' · ')[0]} in {'S/log l' if c.metric == 'entropy_norm' else c.metric.upper()}"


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


def table(b: Bundle, cfg: ClaimsConfig) -> str:
    """One row per claim of the variance study (conf/claims/variance.yaml), levers in the file's order."""
    from ablate.world import KINDS

    runs = b.by_label()
    val: dict[str, list[float]] = {}
    for r in b.finished():
        if "val.ade_ratio" in r["metrics"]:
            val.setdefault(label_of(r), []).append(float(r["metrics"]["val.ade_ratio"]))
    out = ["| lever | effect | seeds | mean | per-seed SD | SD / default's | seeds for 80 % (α 0.05) | scenes' share of the "
           "variance | validation ADE / CV of A, B, D, E |", "|---|---|---|---|---|---|---|---|---|"]
    base: dict[str, float] = {}
    for c in cfg.claims:
        name, what = lever(c.a), effect(c)
        rows = {v: next((k for k in runs if k.partition(" · ")[0] == v and lever(k) == name), None) for v in "ABDE"}
        ade = [float(np.mean(val[k])) if k in val else float("nan") for k in rows.values()]
        ades = ", ".join("–" if math.isnan(a) else f"{a:.3f}" for a in ade)
        seeds, per_seed, _ = paired_effects(runs, c, KINDS)
        if len(per_seed) < 2:
            out.append(f"| {name} | {what} | {len(per_seed)} | – | – | – | – | – | {ades} |")
            continue
        sd, mean = float(np.std(per_seed, ddof=1)), float(np.mean(per_seed))
        if name == "default":
            base[what] = sd
        ratio = sd / base[what] if base.get(what) else float("nan")
        share = scene_variance(runs, c, KINDS) / sd**2 if sd > 0 else float("nan")
        sesoi = cfg.sesoi[c.metric].value if c.metric in cfg.sesoi else None
        need = seeds_needed(c, per_seed, sesoi, cfg.alpha)
        out.append(f"| {name} | {what} | {len(seeds)} | {mean:+.4f} | {sd:.4f} | {'–' if math.isnan(ratio) else f'{ratio:.2f}'} | "
                   f"{need if need is not None else '–'} | {'–' if math.isnan(share) else f'{share:.2f}'} | {ades} |")
    return "\n".join(out)
