"""The table model of a sweep, shared by the report's renderers (render.py) and the page (html.py): the metrics
and their directions, the cells over seeds, the collection from MLflow, the best per column, the per-kind and
diagnostics tables."""

from __future__ import annotations

import math
import re
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from ablate import tracking
from ablate.drive.config import POLICIES  # the references, closed_loop_ref.<policy>.<metric>
from ablate.world.config import KINDS

# metric key in MLflow -> (column, lower is better; None: no direction, nothing marked)
METRICS = {
    "test.ade": ("ADE (m)", True),
    "test.ade_ratio": ("ADE / CV", True),
    "test.decision_ade_ratio": ("decision ADE / CV", True),
    "test.rest_ade_ratio": ("rest ADE / CV", True),
    "test.fde": ("FDE (m)", True),
    "test.collision_m2": ("collision (m²)", True),
    "test.collision_rate": ("collision rate", True),
    "test.offroad_rate": ("off-road rate", True),
    "closed_loop.score": ("closed-loop score", False),
    "closed_loop.collision_at_fault": ("CL at-fault collision", True),
    "closed_loop.progress": ("CL progress", False),
    "test.entropy": ("S(α)", True),
    "test.entropy_norm": ("S/log l", True),
    "test.cause_mass": ("mass on cause", False),
    "test.cause_lift": ("lift", False),
    "test.cause_hit": ("hit rate", False),
    "test.cause_lift_over_baseline": ("lift over trivial", False),  # over the better of uniform and the road ahead
    "test.sanity_rho": ("sanity ρ (weights random)", True),  # ablate/interpret/faithful.py: lower = the map changed
    "test.sanity_pass": ("sanity check passed", False),
    "test.faithfulness_m": ("faithfulness (m)", False),  # the plan's change, the attended element deleted, minus a control's
    "test.cf_jsd": ("CF shift (JSD)", False),
    "test.cf_mass_left": ("CF mass left", False),
    "test.cf_traj_change_m": ("CF traj. change (m)", None),
    "test.cv_ade": ("const.-vel. ADE", True),
}
# why a driver is wrong: the decoder's error decomposed, the implied speed, top-1 cell accuracy per step
DIAGNOSTICS = {
    "test.ade": "argmax + offset",
    "test.ade_centre": "argmax, zero offset",
    "test.ade_true_cell": "true cell + offset",
    "test.ade_soft": "soft-argmax",
    "test.speed_error_mps": "speed error (m/s)",
    "test.top1": "top-1 cell",
    "test.top1_k1": "top-1 k=1",
    "test.top1_k5": "top-1 k=5",
    "test.top1_k10": "top-1 k=10",
    "test.ade_k1": "ADE k=1",
    "test.ade_k10": "ADE k=10",
    "test.cv_ade_k10": "CV k=10",
    "test.decision_share": "decision share",
    # the rest (steady driving, where constant velocity is nearly exact): is the loss to CV the cell or the offset?
    "test.rest_ade": "rest: argmax + offset",
    "test.rest_ade_centre": "rest: zero offset",
    "test.rest_ade_true_cell": "rest: true cell + offset",
    "test.rest_cv_ade": "rest: CV",
}
PER_STEP = re.compile(r"test\.(ade|cv_ade|top1)_k\d+")  # in the CSV
# the closed-loop table: the rules as rates over scenes, progress and score as means (ablate/drive/rules.py)
CLOSED_LOOP = {"score": "score", "collision_at_fault": "at-fault collision", "offroad": "off-road",
               "red_light": "red light", "stop_sign": "stop sign", "crosswalk_yield": "crosswalk", "speeding": "speeding",
               "stuck": "stuck", "progress": "progress", "ttc_min_s": "min TTC (s)", "jerk_max": "max jerk"}
# does open-loop ADE predict driving? validation ADE against the closed-loop score (the test scenes', and the
# validation scenes' where the runs drove them), ranked across a study's runs
OPEN_CLOSED = ("val.ade", "closed_loop.score", "val.closed_loop.score")
MIN_RUNS_RANKED = 5
REFERENCE_NAMES = {"expert": "expert (reference)", "cv": "constant velocity (reference)", "idm": "IDM (reference)",
                   "tracked": "expert's plans, tracked (reference)"}
SUITE = re.compile(r"suite\.(\w+)\.pass")  # a stress suite's pass rate (ablate/drive/suites.py)
# a run's own drives per scenario kind: where a variant fails (the references log no kinds)
CL_BY_KIND = ("score", "collision_at_fault", "stuck")
CL_KIND = re.compile(rf"({'|'.join(CL_BY_KIND)})\.({'|'.join(KINDS)})")
FAILED = re.compile(r"suite\.(\w+)\.fail\.\w+")  # the share of its scenes failed by one reason
# also reported per scenario kind: test.cause_lift.<kind>; "nonroad": every sample whose cause is not the road
BY_KIND = ("test.cause_lift", "test.cause_hit", "test.ade_ratio", "test.cause_lift_over_baseline",
           "test.road_ahead_cause_lift", "test.road_ahead_cause_hit")


def needs_world(metric: str) -> bool:
    """Whether a metric (a logged key, `test.` optional, or a per-sample one) needs the procedural world: the true
    causes' scores, the counterfactual pairs and deletions (which change a scene), the stress suites, and what a log
    cannot judge (data.config.LOG_NA). A log's runs (data.source=womd) have them n/a: never zero, never left out
    silently; their closed loops (validation and test) are log replay."""
    from ablate.data.config import LOG_NA

    m = metric.removeprefix("test.").removeprefix("val.")
    cl = m.removeprefix("closed_loop.").removeprefix("closed_loop_")
    return ("cause" in m or m.startswith(("cf_", "faith", "closed_loop.cf_", "closed_loop_cf_", "closed_loop.suite",
                                          "closed_loop.attention")) or (m != cl and cl in LOG_NA))


def from_logs(r: dict) -> bool:
    """A run record trained and tested on a log dataset (its data_source tag, or its bundle record's)."""
    return (r.get("data_source") or r.get("tags", {}).get("ablate.data_source") or "world") != "world"


def t95(dof: int) -> float:
    """The two-sided 95 % Student t quantile."""
    from scipy import stats

    return float(stats.t.ppf(0.975, dof))


@dataclass
class Cell:
    values: list[float]
    na: bool = False  # the row's runs cannot have this metric (needs_world on a log): "n/a", not "–"

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return statistics.fmean(self.values) if self.values else float("nan")

    @property
    def std(self) -> float:
        return statistics.stdev(self.values) if self.n > 1 else 0.0

    @property
    def ci95(self) -> float:
        return t95(self.n - 1) * self.std / math.sqrt(self.n) if self.n > 1 else float("nan")


@dataclass
class Report:
    rows: dict[str, dict[str, Cell]]  # row label (a configuration: "B", "B · attention=atrous") -> metric -> cell
    runs: list[dict]  # every child run: name, label, variant, seed, status
    kinds: dict[str, dict[str, Cell]] = field(default_factory=dict)  # label -> "test.cause_lift.<kind>" -> cell
    diagnostics: dict[str, dict[str, Cell]] = field(default_factory=dict)  # label -> DIAGNOSTICS key -> cell
    closed: dict[str, dict[str, Cell]] = field(default_factory=dict)  # label or reference -> CLOSED_LOOP key -> cell
    per_run: list[dict[str, float]] = field(default_factory=list)  # each FINISHED run's OPEN_CLOSED metrics it has
    claims: str = ""  # the claims table (Markdown), when the sweep has the variants and their samples
    stability: str = ""  # the attention maps' agreement across seeds (Markdown; render.stability)
    faith_kinds: str = ""  # faithfulness per scenario kind, from the deletion scenes (Markdown; render.faithfulness_by_kind)
    markdown: str = ""
    paths: dict[str, Path] = field(default_factory=dict)
    shown: list[str] | str | None = None  # the Markdown's and the LaTeX's columns (None: the compact default)

    @property
    def base(self) -> str | None:
        """The row the Δ is taken against: A's preset when the table has it, else the first row."""
        return "A" if "A" in self.rows else next(iter(sorted(self.rows)), None)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.runs if r["status"] != "FINISHED"]

    def commits(self) -> dict[str, list[str]]:
        """Row -> the commits that computed its finished runs (a reused run keeps the commit that computed it)."""
        out: dict[str, set[str]] = {}
        for r in self.runs:
            if r["status"] == "FINISHED":
                out.setdefault(r["label"], set()).add(r.get("commit", "unknown")[:12])
        return {k: sorted(v) for k, v in out.items()}


def sweep_records(store, parent_id: str) -> list[dict]:
    """Every child run of a sweep as a plain record: name, variant, seed, status, ids, error, metrics, tags."""
    return [{"name": r.name, "variant": r.tags.get("ablate.variant", "?"), "label": r.tags.get("ablate.label", ""),
             "seed": r.tags.get("ablate.seed"),
             "status": r.status, "run_id": r.run_id, "error": r.tags.get("ablate.error", ""),
             "source_id": r.tags.get("ablate.reused_run", r.run_id), "metrics": dict(r.metrics),
             "tags": {k: v for k, v in r.tags.items() if k.startswith("ablate.")}} for r in tracking.sweep_children(store, parent_id)]


def collect(store, parent_id: str) -> Report:
    return build(sweep_records(store, parent_id))


def slug(label: str) -> str:
    """A row label as a file name: "B · attention=atrous" -> "B-attention-atrous"."""
    return re.sub(r"[^A-Za-z0-9_.]+", "-", label).strip("-") or "row"


def label_of(r: dict) -> str:
    """A run record's row: its configuration's label (the bare variant for its preset, and for runs from before
    labels were tagged)."""
    return r.get("label") or r["variant"]


def labelled(records: list[dict]) -> list[dict]:
    """Records with their row label set; two configurations under one label (runs of two sweeps, or of two
    versions of the schema) keep apart, each label suffixed with its config key: no run ever joins another's row."""
    keys: dict[str, set[str]] = {}
    key = lambda r: r.get("config_key") or r.get("tags", {}).get("ablate.config_key", "")
    for r in records:
        keys.setdefault(label_of(r), set()).add(key(r))
    return [{**r, "label": label_of(r) if len(keys[label_of(r)]) == 1 else f"{label_of(r)} [{key(r)[:8]}]"} for r in records]


def build(records: list[dict]) -> Report:
    """The table model of run records (`sweep_records`, or a results bundle's): one row per configuration."""
    rows: dict[str, dict[str, Cell]] = {}
    kinds: dict[str, dict[str, Cell]] = {}
    diags: dict[str, dict[str, Cell]] = {}
    closed: dict[str, dict[str, Cell]] = {}
    info = []
    for r in sorted(labelled(records), key=lambda r: (r["label"], str(r["seed"]))):
        v = r["label"]
        info.append({**{k: r[k] for k in ("name", "label", "variant", "seed", "status", "run_id", "error", "source_id")},
                     "commit": r.get("commit") or r.get("tags", {}).get("ablate.git_commit", "unknown")})
        if r["status"] != "FINISHED":
            continue
        cells = rows.setdefault(v, {k: Cell([]) for k in METRICS})
        for k in METRICS:
            x = r["metrics"].get(k)
            if x is not None and math.isfinite(x):
                cells[k].values.append(x)
            elif from_logs(r) and needs_world(k):
                cells[k].na = True
        for k, x in r["metrics"].items():
            if k.startswith(tuple(f"{m}." for m in BY_KIND)) and math.isfinite(x):
                kinds.setdefault(v, {}).setdefault(k, Cell([])).values.append(x)
            if (k in DIAGNOSTICS or PER_STEP.fullmatch(k)) and math.isfinite(x):
                diags.setdefault(v, {}).setdefault(k, Cell([])).values.append(x)
            who, m = v, k.removeprefix("closed_loop.")  # the run's own drive; its references' are prefixed
            if k.startswith("closed_loop_ref."):
                who, _, m = k.removeprefix("closed_loop_ref.").partition(".")
            if k.startswith(("closed_loop.", "closed_loop_ref.")) and math.isfinite(x) \
                    and (m in CLOSED_LOOP or SUITE.fullmatch(m) or FAILED.fullmatch(m) or CL_KIND.fullmatch(m)):
                closed.setdefault(who, {}).setdefault(m, Cell([])).values.append(x)
    per_run = [{k: r["metrics"][k] for k in OPEN_CLOSED if math.isfinite(r["metrics"].get(k, math.nan))}
               for r in records if r["status"] == "FINISHED"]
    return Report(rows, info, kinds, diags, closed, per_run)


def columns(rep: Report) -> list[str]:
    return [k for k in METRICS if any(c[k].n or c[k].na for c in rep.rows.values())]


def best(rep: Report, k: str) -> set[str]:
    """The rows holding the column's best mean (ties share it; a column where all tie marks none)."""
    means = {v: c[k].mean for v, c in rep.rows.items() if c[k].n}
    if len(means) < 2 or METRICS[k][1] is None:
        return set()
    best = (min if METRICS[k][1] else max)(means.values())
    winners = {v for v, m in means.items() if m == best}
    return winners if len(winners) < len(means) else set()


# the compact default of the Markdown, the LaTeX and the Fig. 6 columns: the paper's headline metrics, ours beside
# them; `ablate-report --columns all` (or any list) chooses others; the CSV and the page's full table keep them all
COMPACT = ("test.ade", "test.ade_ratio", "test.fde", "test.collision_m2", "closed_loop.score", "test.entropy_norm",
           "test.cause_lift")
FIG6 = ("test.ade", "test.fde", "test.collision_m2", "test.entropy_norm")  # the paper's Fig. 6, in its order


def pick(rep: Report, names: list[str] | tuple[str, ...] | str | None = None) -> list[str]:
    """The table's columns: `names` (metric keys, `test.` optional; "all": every column with a value), else the
    compact default; only columns some row has a value for. An unknown name raises, naming the known ones."""
    have = columns(rep)
    if names == "all":
        return have
    wanted = list(COMPACT if names is None else names.split(",") if isinstance(names, str) else names)
    out = []
    for n in (n.strip() for n in wanted if n.strip()):
        k = n if n in METRICS else f"test.{n}"
        if k not in METRICS:
            raise ValueError(f"no column {n!r}; known: {', '.join(m.removeprefix('test.') for m in METRICS)} (or all)")
        out.append(k)
    return [k for k in out if k in have]


def cell(rep: Report, row: str, k: str, style: str = "md", delta: bool = True) -> str:
    """One table cell, the same for Markdown, LaTeX and HTML: mean ± std over seeds (the mean alone for one seed),
    the Δ against the base row (Markdown), the best bold; "–" where the row has no value (a variant without
    attention), "n/a" where it cannot have one (needs_world, on a log)."""
    c = rep.rows[row][k]
    if not c.n:
        return "n/a" if c.na else "--" if style == "latex" else "–"
    pm = r" $\pm$ " if style == "latex" else " ± "
    text = f"{c.mean:.3f}{pm}{c.std:.3f}" if c.n > 1 else f"{c.mean:.3f}"
    base = rep.base
    if delta and style == "md" and base is not None and row != base and rep.rows[base][k].n:
        text += f" (Δ {c.mean - rep.rows[base][k].mean:+.3f})"
    if row in best(rep, k):
        text = {"md": f"**{text}**", "latex": f"\\textbf{{{text}}}", "html": f"<b>{text}</b>"}[style]
    return text


def seeds(rep: Report, row: str) -> int:
    return max((c.n for c in rep.rows[row].values()), default=0)


def caption(rep: Report) -> str:
    base = rep.base
    against = "A" if base == "A" else f"{base}, the first row: the table has no A"
    logs = any(c.na for cells in rep.rows.values() for c in cells.values())
    return (f"mean ± std over seeds (Δ against {against}); bold: the best per column; 95 % intervals in the CSV. "
            + ("n/a: the runs' scenes are logs (data.source=womd), whose causes are unknown and which no world can "
               "change or drive in. " if logs else ""))


def kind_names(rep: Report) -> list[str]:
    """The scenario kinds in the per-kind metrics, "nonroad" (causes other than the road) last."""
    names = {k.split(".")[-1] for cells in rep.kinds.values() for k in cells}
    return sorted(names - {"nonroad"}) + (["nonroad"] if "nonroad" in names else [])


def fmt(c: Cell | None, digits: int = 3) -> str:
    return "–" if c is None or not c.n else f"{c.mean:.{digits}f}"


def diagnostics(rep: Report) -> str:
    """Why a driver is wrong: the decoder's ADE under four decoders, the implied speed error, top-1 cell accuracy."""
    keys = [k for k in DIAGNOSTICS if any(k in cells for cells in rep.diagnostics.values())]
    out = ["decoder and per-step diagnostics, test split (mean over seeds; per step in the CSV)", "",
           "| configuration | " + " | ".join(DIAGNOSTICS[k] for k in keys) + " |", "|---|" + "---|" * len(keys)]
    for v, cells in sorted(rep.diagnostics.items()):
        out.append(f"| {v} | " + " | ".join(fmt(cells.get(k)) for k in keys) + " |")
    return "\n".join(out)


# does the attention explain the model (ablate/interpret/faithful.py)? beside the seeds' spread (render.stability)
EXPLAINS = ("test.faithfulness_m", "test.sanity_rho", "test.sanity_pass", "test.cause_lift_over_baseline")


def explains(rep: Report) -> str:
    """Per configuration with an attention map: faithfulness by deletion, the model-randomisation sanity check and
    the lift over the better trivial map, mean ± std over seeds. "" where no row has any of them."""
    from ablate.interpret.faithful import SANITY_MAX_RHO

    rows = [v for v in sorted(rep.rows) if any(rep.rows[v][k].n for k in EXPLAINS)]
    if not rows:
        return ""
    out = ["attention that explains, test split: faithfulness (m): the plan's change when the element under the "
           "attention's peak is deleted by re-simulation, minus the change for an unattended element of the same kind "
           "(0: the map points at nothing the plan uses); sanity ρ: the rank correlation of the trained model's maps with "
           "those of the same model, its weights re-initialised from the top down, every layer group random (near 1: "
           "the map does not depend on what was learnt); passed: the share of runs with that ρ below "
           f"{SANITY_MAX_RHO}; lift over trivial: the lift over the better of a uniform map "
           "and the road ahead (1: no better than a map that knows nothing)", "",
           "| configuration | n | " + " | ".join(METRICS[k][0] for k in EXPLAINS) + " |", "|---|---|" + "---|" * len(EXPLAINS)]
    for v in rows:
        out.append(f"| {v} | {seeds(rep, v)} | " + " | ".join(cell(rep, v, k, delta=False) for k in EXPLAINS) + " |")
    return "\n".join(out)


def by_kind(rep: Report) -> str:
    """Per scenario kind: ADE against constant velocity, and attention on the true cause: lift (hit rate)."""
    kinds = kind_names(rep)
    header = ["| configuration | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
    ratio = [k for k in kinds if k != "nonroad"]
    out = ["ADE / CV per scenario kind, test split", "", "| configuration | " + " | ".join(ratio) + " |",
           "|---|" + "---|" * len(ratio)]
    for v, cells in sorted(rep.kinds.items()):
        out.append(f"| {v} | " + " | ".join(fmt(cells.get(f"test.ade_ratio.{k}"), 2) for k in ratio) + " |")
    attn = [(v, cells) for v, cells in sorted(rep.kinds.items()) if any(k.startswith("test.cause_") for k in cells)]
    if attn:
        out += ["", "attention on the cause per scenario kind: lift (hit rate), test split; nonroad: every sample "
                "whose cause is not the road itself", ""] + header
        for v, cells in attn:
            parts = []
            for kind in kinds:
                lift, hit = cells.get(f"test.cause_lift.{kind}"), cells.get(f"test.cause_hit.{kind}")
                parts.append(f"{lift.mean:.2f} ({hit.mean:.2f})" if lift and hit else "–")
            out.append(f"| {v} | " + " | ".join(parts) + " |")
        road = next((cells for _, cells in attn if any(k.startswith("test.road_ahead_cause_lift.") for k in cells)), None)
        if road is not None:  # the same test scenes for every row: the trivial map's scores are one row
            out.append("| *road ahead (a trivial map)* | " + " | ".join(
                f"{road[f'test.road_ahead_cause_lift.{k}'].mean:.2f} ({road[f'test.road_ahead_cause_hit.{k}'].mean:.2f})"
                if f"test.road_ahead_cause_lift.{k}" in road else "–" for k in kinds) + " |")
            out += ["", "lift over the better trivial map (uniform, or the road ahead: the ego's route as far as its "
                    "speed carries it over the plan), test split; 1 = no better than a map that knows nothing", "", *header]
            for v, cells in attn:
                out.append(f"| {v} | " + " | ".join(fmt(cells.get(f"test.cause_lift_over_baseline.{k}"), 2) for k in kinds)
                           + " |")
    return "\n".join(out)


def open_vs_closed(rep: Report) -> str:
    """Spearman's rank correlation between validation ADE and each closed-loop score across the runs, with a 95 %
    bootstrap interval (paired resampling of runs, scipy.stats.bootstrap, seeded): "" with fewer than
    MIN_RUNS_RANKED runs that have both."""
    import numpy as np
    from scipy import stats

    out = []
    for score, where in (("closed_loop.score", "the test scenes"), ("val.closed_loop.score", "the validation scenes")):
        both = [(r["val.ade"], r[score]) for r in rep.per_run if "val.ade" in r and score in r]
        if len(both) < MIN_RUNS_RANKED:
            continue
        x, y = (np.array(v) for v in zip(*both))
        rho = float(stats.spearmanr(x, y).statistic)
        if not math.isfinite(rho):
            out.append(f"- validation ADE against the closed-loop score on {where}: no rank correlation (one of them "
                       f"is the same for all {len(both)} runs)")
            continue
        ci = stats.bootstrap((x, y), lambda a, b: stats.spearmanr(a, b).statistic, paired=True, vectorized=False,
                             n_resamples=2000, method="percentile", rng=np.random.default_rng(0)).confidence_interval
        out.append(f"- validation ADE against the closed-loop score on {where}, {len(both)} runs: Spearman's ρ "
                   f"{rho:+.2f} (95 % bootstrap interval [{ci.low:+.2f}, {ci.high:+.2f}]; ρ < 0: a lower ADE drives better)")
    return "open loop against closed loop, across the runs:\n\n" + "\n".join(out) if out else ""


def closed_loop(rep: Report) -> str:
    """The closed-loop table: the references (every run drove them on its own test scenes: their mean) first."""
    order = [w for w in POLICIES if w in rep.closed] + sorted(w for w in rep.closed if w not in POLICIES)
    out = ["closed loop, the first test scenes driven for closed_loop.horizon_s (ablate/drive/): rates of the rules "
           "over scenes, means of the rest; the score's formula is in ablate/drive/rules.py", "",
           "| policy | " + " | ".join(CLOSED_LOOP.values()) + " |", "|---|" + "---|" * len(CLOSED_LOOP)]
    for w in order:
        out.append(f"| {REFERENCE_NAMES.get(w, w)} | " + " | ".join(fmt(rep.closed[w].get(k)) for k in CLOSED_LOOP) + " |")
    kinds = [k for k in KINDS if any(f"score.{k}" in cells for cells in rep.closed.values())]
    if kinds:
        out += ["", "closed loop per scenario kind, the runs' own drives: the score, and in parentheses the share of "
                "the kind's scenes with an at-fault collision / stuck", "",
                "| policy | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
        for w in order:
            c = rep.closed[w]
            if any(f"score.{k}" in c for k in kinds):
                out.append(f"| {REFERENCE_NAMES.get(w, w)} | " + " | ".join(
                    f"{c[f'score.{k}'].mean:.2f} ({c[f'collision_at_fault.{k}'].mean:.2f} / {c[f'stuck.{k}'].mean:.2f})"
                    if all(f"{m}.{k}" in c for m in CL_BY_KIND) else "–" for k in kinds) + " |")
    suites = sorted({m.group(1) for cells in rep.closed.values() for k in cells if (m := SUITE.fullmatch(k))})
    if suites:
        out += ["", "stress suites (ablate/drive/suites.py): the share of each suite's scenes passed", "",
                "| policy | " + " | ".join(suites) + " |", "|---|" + "---|" * len(suites)]
        out += [f"| {REFERENCE_NAMES.get(w, w)} | " + " | ".join(fmt(rep.closed[w].get(f"suite.{n}.pass")) for n in suites)
                + " |" for w in order if any(f"suite.{n}.pass" in rep.closed[w] for n in suites)]
        failed = [w for w in order if any(FAILED.fullmatch(k) for k in rep.closed[w])]
        if failed:
            from ablate.drive.suites import why_cell

            out += ["", "why the drives failed: the share of each suite's scenes by each reason (a drive can fail by "
                    "several; ablate/drive/suites.py)", "", "| policy | " + " | ".join(suites) + " |",
                    "|---|" + "---|" * len(suites)]
            for w in failed:
                means = {f"closed_loop.{k}": c.mean for k, c in rep.closed[w].items()}
                out.append(f"| {REFERENCE_NAMES.get(w, w)} | " + " | ".join(why_cell(n, means.get) for n in suites) + " |")
    if ranked := open_vs_closed(rep):
        out += ["", ranked]
    return "\n".join(out)
