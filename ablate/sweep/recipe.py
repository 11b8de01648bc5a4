"""The recipe's own ablation: a sweep over `recipe=` (conf/recipe/, each one lever changed from the configured
recipe) x variants x seeds, as one table: `ablate-report --recipe docs/recipe.md`. A lever's default is chosen
on this table, so it reads the validation split: the test split stays for the results."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

HEADLINE = "val.ade_ratio"
COLUMNS = {HEADLINE: "ADE / CV", "val.decision_ade_ratio": "decision / CV", "val.rest_ade_ratio": "rest / CV",
           "train.samples_per_s": "samples/s"}
CONF = Path(__file__).resolve().parents[2] / "conf" / "recipe"


def describe(lever: str) -> str:
    """The first comment line of conf/recipe/<lever>.yaml after the package line: what the lever changes."""
    path = CONF / f"{lever}.yaml"
    if not path.exists():
        return ""
    lines = [ln[1:].strip() for ln in path.read_text().splitlines() if ln.startswith("#") and "@package" not in ln]
    return lines[0] if lines else ""


def collect(store, parent_id: str) -> dict[tuple[str, str], dict[str, list[float]]]:
    """(lever, variant) -> metric -> values over seeds, for the sweep's FINISHED children."""
    runs = store.client.search_runs([store.experiment_id], f"tags.mlflow.parentRunId = '{parent_id}'", max_results=5000)
    out: dict[tuple[str, str], dict[str, list[float]]] = {}
    for r in runs:
        if r.info.status != "FINISHED":
            continue
        source = r
        if (reused := r.data.tags.get("ablate.reused_run")) is not None:
            source = store.client.get_run(reused)
        key = (r.data.tags.get("ablate.choice.recipe", "default"), r.data.tags.get("ablate.variant", "?"))
        cells = out.setdefault(key, {k: [] for k in COLUMNS})
        for k in COLUMNS:
            x = source.data.metrics.get(k)
            if x is not None and math.isfinite(x):
                cells[k].append(x)
    return out


def _mean(xs: list[float]) -> float:
    return statistics.fmean(xs) if xs else float("nan")


def table(cells: dict[tuple[str, str], dict[str, list[float]]]) -> str:
    variants = sorted({v for _, v in cells})
    levers = ["default"] + sorted({lv for lv, _ in cells} - {"default"})
    head = ["lever", "what it changes"] + [f"{v} {COLUMNS[k]}" for v in variants for k in COLUMNS] + \
           [f"{v} Δ ADE / CV" for v in variants]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for lv in levers:
        row = [f"`{lv}`", describe(lv)]
        for v in variants:
            c = cells.get((lv, v), {})
            for k in COLUMNS:
                xs = c.get(k, [])
                digits = 0 if k == "train.samples_per_s" else 3
                row.append("–" if not xs else f"{_mean(xs):.{digits}f}" + (f" (n={len(xs)})" if k == HEADLINE else ""))
        for v in variants:
            base, mine = cells.get(("default", v), {}).get(HEADLINE, []), cells.get((lv, v), {}).get(HEADLINE, [])
            row.append("–" if lv == "default" or not base or not mine else f"{_mean(mine) - _mean(base):+.3f}")
        out.append("| " + " | ".join(row) + " |")
    out += ["", "ADE / CV: validation ADE over constant velocity's on the same samples, mean over seeds (lower is better); "
            "decision: samples where the expert departs from constant velocity by more than 1 m; rest: the others. "
            "Δ: the lever's ADE / CV minus the configured recipe's (negative: the lever helps)."]
    return "\n".join(out)
