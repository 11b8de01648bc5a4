"""Tables of one-change sweeps over a config group of `@package _global_` files, each the configured defaults
with one change: the recipe's own ablation (`recipe=`, conf/recipe/, at equal steps: `ablate-report --recipe
docs/recipe.md`) and the model and batch shapes (`shape=`, conf/shape/, at equal wall time, trainer.budget_s:
`ablate-report --shapes docs/shapes.md`). A default is chosen on these tables, so they read the validation split:
the test split stays for the results."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from pathlib import Path

HEADLINE = "val.ade_ratio"
COLUMNS = {HEADLINE: "ADE / CV", "val.decision_ade_ratio": "decision / CV", "val.rest_ade_ratio": "rest / CV",
           "val.closed_loop.score": "CL score", "val.closed_loop.collision_at_fault": "CL at-fault",
           "val.closed_loop.speeding": "CL speeding", "val.closed_loop.stuck": "CL stuck",
           "val.closed_loop.red_light": "CL red light", "val.closed_loop.stop_sign": "CL stop sign",
           "train.samples_per_s": "samples/s"}
DELTAS = (HEADLINE, "val.closed_loop.score")  # each row's change against the default: open loop and closed loop
COUNTS = ("train.samples_per_s", "train.steps")  # printed without decimals
COMMITS = "commit"  # a row's cell of the commits that trained its runs: what "the configured recipe" was for them
SETTING = "setting"  # a row's sweep setting ("trainer.steps=3000"): its baseline is the default at the same setting
CONF = Path(__file__).resolve().parents[2] / "conf"


@dataclass(frozen=True)
class Study:
    """What a one-change sweep over a config group is called and shows: its row noun, its `ablate-report` flag,
    its document's title and sentence, its columns."""
    noun: str
    flag: str
    title: str
    what: str
    columns: dict[str, str]


STUDIES = {
    "recipe": Study("lever", "--recipe", "# The recipe's own ablation", "Each lever is the configured recipe (conf/) "
                    "with one change (conf/recipe/<lever>.yaml); a lever that does not help stays off.", COLUMNS),
    "shape": Study("shape", "--shapes", "# Model and batch shapes at equal wall time", "Each shape is the configured "
                   "default (conf/) with one change (conf/shape/<shape>.yaml), trained for the same seconds of training "
                   "steps (trainer.budget_s): the accuracy each buys in that time.",
                   {**COLUMNS, "train.steps": "steps"}),  # a shape's steps: what its time bought
}


def describe(lever: str, group: str = "recipe") -> str:
    """The first comment line of conf/<group>/<lever>.yaml after the package line: what the lever changes (and the
    sweep's own setting, where the row has one)."""
    lever, _, extra = lever.split(" [")[0].partition(" · ")
    path = CONF / group / f"{lever}.yaml"
    lines = [ln[1:].strip() for ln in path.read_text().splitlines() if ln.startswith("#") and "@package" not in ln] \
        if path.exists() else []
    what = lines[0] if lines else ""
    return f"{what}; here with {extra}" if extra else what


def setting(overrides: str, group: str = "recipe") -> str:
    """What a sweep's command line sets for every job beyond its lever, variant and seed ("data.train.departures=0.15"),
    where that changes what the jobs compute: "" for none. Part of its rows' names where sweeps are pooled, so that
    a lever run at another setting keeps a row of its own."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from ablate.identity import NOT_IDENTITY

    own = (group, "variant", "seed", "experiment")
    kept = []
    for o in OverridesParser.create().parse_overrides(overrides.split()):
        key = o.key_or_group.lstrip("+~")
        if o.is_sweep_override() or key in own or key.startswith("hydra") or any(
                key == n or key.startswith(n + ".") for n in NOT_IDENTITY):
            continue
        kept.append(o.input_line or "")
    return " · ".join(kept)


def collect(b, group: str = "recipe") -> dict[tuple[str, str], dict]:
    """(lever, variant) -> metric -> {seed: value}, for a bundle's FINISHED runs (one per configuration: a run
    two sweeps share counts once), plus the row's commits (COMMITS) and its sweep setting (SETTING); the lever
    named with its sweep's own setting, if any ("departures · data.train.departures=0.15"). Runs of two
    configurations under one name (the configured recipe before and after a default changed) keep apart, each name
    suffixed with its config key: no run joins another's row."""
    columns = STUDIES[group].columns
    named = []
    for r in b.finished():
        extra = setting(b.sweeps.get(r.get("parent", ""), {}).get("overrides", ""), group)
        lever = r.get("choices", {}).get(group, "default")
        named.append(((f"{lever} · {extra}" if extra else lever, r["variant"]), extra, r))
    keys: dict[tuple[str, str], set[str]] = {}
    for key, _, r in named:
        keys.setdefault(key, set()).add(r["config_key"])
    out: dict[tuple[str, str], dict] = {}
    for i, ((lever, variant), extra, r) in enumerate(named):
        if len(keys[lever, variant]) > 1:
            lever = f"{lever} [{r['config_key'][:8]}]"
        cells = out.setdefault((lever, variant), {**{k: {} for k in columns}, COMMITS: [], SETTING: extra})
        seed = r["seed"] if r.get("seed") is not None else f"run{i}"  # a run without a seed pairs with none
        for k in columns:
            x = r["metrics"].get(k)
            if x is not None and math.isfinite(x):
                cells[k][seed] = x
        if r.get("commit", "unknown")[:7] not in cells[COMMITS]:
            cells[COMMITS].append(r.get("commit", "unknown")[:7])
    return out


def delta(mine: dict, base: dict) -> str:
    """The row's change against its baseline, paired by seed: the mean difference over the seeds both have, with
    its 95 % t-interval where there are two or more; "–" where they share no seed."""
    from ablate.report.claims import interval

    common = sorted(set(mine) & set(base), key=str)
    if not common:
        return "–"
    mean, (lo, hi) = interval([mine[s] - base[s] for s in common])
    return f"{mean:+.3f}" + (f" [{lo:+.3f}, {hi:+.3f}], n={len(common)}" if len(common) > 1 else " (n=1)")


def _mean(xs: list[float]) -> float:
    return statistics.fmean(xs) if xs else float("nan")


def table(cells: dict[tuple[str, str], dict], group: str = "recipe") -> str:
    """What each row changes, then one row per (row, variant) that has runs: the default's first, a variant's
    rows together, so that the table stays as narrow with six variants as with one."""
    study = STUDIES[group]
    columns = study.columns
    variants = sorted({v for _, v in cells})
    levers = ["default"] + sorted({lv for lv, _ in cells} - {"default"})
    out = [f"| {study.noun} | what it changes |", "|---|---|"]
    out += [f"| `{lv}` | {describe(lv, group)} |" for lv in levers]
    head = [study.noun, "variant", "commit"] + [columns[k] for k in columns] + [f"Δ {columns[k]}" for k in DELTAS]
    out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for lv in levers:
        for v in variants:
            if (lv, v) not in cells:
                continue
            c = cells[lv, v]
            row = [f"`{lv}`", v, ", ".join(c[COMMITS])]
            for k in columns:
                xs = list(c[k].values())
                cell = "–" if not xs else f"{_mean(xs):.{0 if k in COUNTS else 3}f}"
                if xs and k == HEADLINE:  # its range over seeds, and how many
                    cell += f" ({min(xs):.3f}–{max(xs):.3f}, n={len(xs)})" if len(xs) > 1 else f" (n={len(xs)})"
                row.append(cell)
            base = cells.get((f"default · {c[SETTING]}", v)) or cells.get(("default", v))
            for k in DELTAS:
                row.append("–" if lv.startswith("default") or base is None else delta(c[k], base[k]))
            out.append("| " + " | ".join(row) + " |")
    out += ["", "ADE / CV: validation ADE over constant velocity's on the same samples, mean over seeds with their range (lower is better); "
            "decision: samples where the expert departs from constant velocity by more than 1 m; rest: the others. "
            "CL: the validation scenes driven in closed loop (closed_loop.val_scenes): the mean score (higher is "
            "better) and the share of scenes with an at-fault collision, speeding, stuck (stopped where the expert went on), "
            "a red light run or a stop sign not stopped at. "
            f"Δ: the {study.noun}'s value minus the configured default's (at the row's sweep setting where the table "
            "has that default), paired by seed: the mean difference over the seeds both rows have, with its 95 % "
            "t-interval and how many seeds pair (ADE / CV: negative helps; CL score: positive helps); – where they "
            "share no seed." + (" steps: the training steps each run reached in the same time (trainer.budget_s)."
                         if "train.steps" in columns else "")]
    return "\n".join(out)
