"""The comparison table of a sweep: per variant, mean +- std and a 95 % interval over seeds, the delta
against A, the best value per column marked; Markdown, CSV, LaTeX and a Fig.-6-style bar chart."""

from __future__ import annotations

import argparse
import csv
import io
import math
import re
import statistics
import sys
from dataclasses import dataclass, field
from pathlib import Path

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
    "test.entropy": ("S(α)", True),
    "test.entropy_norm": ("S/log l", True),
    "test.cause_mass": ("mass on cause", False),
    "test.cause_lift": ("lift", False),
    "test.cause_hit": ("hit rate", False),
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
}
PER_STEP = re.compile(r"test\.(ade|cv_ade|top1)_k\d+")  # in the CSV
# also reported per scenario kind: test.cause_lift.<kind>; "nonroad": every sample whose cause is not the road
BY_KIND = ("test.cause_lift", "test.cause_hit", "test.ade_ratio")


def t95(dof: int) -> float:
    """The two-sided 95 % Student t quantile."""
    from scipy import stats

    return float(stats.t.ppf(0.975, dof))


@dataclass
class Cell:
    values: list[float]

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
    rows: dict[str, dict[str, Cell]]  # variant -> metric -> cell
    runs: list[dict]  # every child run: name, variant, seed, status
    kinds: dict[str, dict[str, Cell]] = field(default_factory=dict)  # variant -> "test.cause_lift.<kind>" -> cell
    diagnostics: dict[str, dict[str, Cell]] = field(default_factory=dict)  # variant -> DIAGNOSTICS key -> cell
    claims: str = ""  # the claims table (Markdown), when the sweep has the variants and their samples
    markdown: str = ""
    paths: dict[str, Path] = field(default_factory=dict)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.runs if r["status"] != "FINISHED"]


def collect(store, parent_id: str) -> Report:
    runs = store.client.search_runs([store.experiment_id], f"tags.mlflow.parentRunId = '{parent_id}'", max_results=5000)
    rows: dict[str, dict[str, Cell]] = {}
    kinds: dict[str, dict[str, Cell]] = {}
    diags: dict[str, dict[str, Cell]] = {}
    info = []
    for r in sorted(runs, key=lambda r: (r.data.tags.get("ablate.variant", ""), r.data.tags.get("ablate.seed", ""))):
        v = r.data.tags.get("ablate.variant", "?")
        info.append({"name": r.info.run_name, "variant": v, "seed": r.data.tags.get("ablate.seed"), "status": r.info.status,
                     "run_id": r.info.run_id, "error": r.data.tags.get("ablate.error", ""),
                     "source_id": r.data.tags.get("ablate.reused_run", r.info.run_id)})
        if r.info.status != "FINISHED":
            continue
        cells = rows.setdefault(v, {k: Cell([]) for k in METRICS})
        for k in METRICS:
            x = r.data.metrics.get(k)
            if x is not None and math.isfinite(x):
                cells[k].values.append(x)
        for k, x in r.data.metrics.items():
            if k.startswith(tuple(f"{m}." for m in BY_KIND)) and math.isfinite(x):
                kinds.setdefault(v, {}).setdefault(k, Cell([])).values.append(x)
            if (k in DIAGNOSTICS or PER_STEP.fullmatch(k)) and math.isfinite(x):
                diags.setdefault(v, {}).setdefault(k, Cell([])).values.append(x)
    return Report(rows, info, kinds, diags)


def _columns(rep: Report) -> list[str]:
    return [k for k in METRICS if any(c[k].n for c in rep.rows.values())]


def _best(rep: Report, k: str) -> set[str]:
    """The variants holding the column's best mean (ties share it; a column where all tie marks none)."""
    means = {v: c[k].mean for v, c in rep.rows.items() if c[k].n}
    if len(means) < 2 or METRICS[k][1] is None:
        return set()
    best = (min if METRICS[k][1] else max)(means.values())
    winners = {v for v, m in means.items() if m == best}
    return winners if len(winners) < len(means) else set()


def markdown(rep: Report) -> str:
    cols = _columns(rep)
    out = ["| variant | n | " + " | ".join(METRICS[k][0] for k in cols) + " |", "|---|---|" + "---|" * len(cols)]
    base = rep.rows.get("A")
    for v, cells in sorted(rep.rows.items()):
        parts = []
        for k in cols:
            c = cells[k]
            if not c.n:
                parts.append("–")
                continue
            s = f"{c.mean:.3f} ± {c.std:.3f}" if c.n > 1 else f"{c.mean:.3f}"  # one seed has no spread
            if base is not None and v != "A" and base[k].n:
                s += f" (Δ {c.mean - base[k].mean:+.3f})"
            parts.append(f"**{s}**" if v in _best(rep, k) else s)
        n = max((c.n for c in cells.values()), default=0)
        out.append(f"| {v} | {n} | " + " | ".join(parts) + " |")
    text = "\n".join(out)
    text += "\n\nmean ± std over seeds (Δ against A); bold: the best per column; 95 % intervals in the CSV. "
    text += ("ADE / CV: against constant velocity on the same samples; decision: samples where the expert's plan "
             "departs from constant velocity by more than 1 m, rest: the others.")
    if rep.diagnostics:
        text += "\n\n" + diagnostics(rep)
    if rep.kinds:
        text += "\n\n" + by_kind(rep)
    if rep.claims:
        text += "\n\nclaims of the paper (and ours), test split\n\n" + rep.claims
    if rep.failed:
        text += "\n\nunfinished runs (FAILED, KILLED or still RUNNING):\n" + "\n".join(f"- {r['name']} ({r['status']}): {r['error'][:200]}" for r in rep.failed)
    return text


def kind_names(rep: Report) -> list[str]:
    """The scenario kinds in the per-kind metrics, "nonroad" (causes other than the road) last."""
    names = {k.split(".")[-1] for cells in rep.kinds.values() for k in cells}
    return sorted(names - {"nonroad"}) + (["nonroad"] if "nonroad" in names else [])


def _fmt(c: Cell | None, digits: int = 3) -> str:
    return "–" if c is None or not c.n else f"{c.mean:.{digits}f}"


def diagnostics(rep: Report) -> str:
    """Why a driver is wrong: the decoder's ADE under four decoders, the implied speed error, top-1 cell accuracy."""
    keys = [k for k in DIAGNOSTICS if any(k in cells for cells in rep.diagnostics.values())]
    out = ["decoder and per-step diagnostics, test split (mean over seeds; per step in the CSV)", "",
           "| variant | " + " | ".join(DIAGNOSTICS[k] for k in keys) + " |", "|---|" + "---|" * len(keys)]
    for v, cells in sorted(rep.diagnostics.items()):
        out.append(f"| {v} | " + " | ".join(_fmt(cells.get(k)) for k in keys) + " |")
    return "\n".join(out)


def by_kind(rep: Report) -> str:
    """Per scenario kind: ADE against constant velocity, and attention on the true cause: lift (hit rate)."""
    kinds = kind_names(rep)
    header = ["| variant | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
    ratio = [k for k in kinds if k != "nonroad"]
    out = ["ADE / CV per scenario kind, test split", "", "| variant | " + " | ".join(ratio) + " |",
           "|---|" + "---|" * len(ratio)]
    for v, cells in sorted(rep.kinds.items()):
        out.append(f"| {v} | " + " | ".join(_fmt(cells.get(f"test.ade_ratio.{k}"), 2) for k in ratio) + " |")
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
    return "\n".join(out)


def to_csv(rep: Report) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["variant", "metric", "n", "mean", "std", "ci95", "delta_vs_A", "best"])
    for v, cells in sorted(rep.rows.items()):
        for k in _columns(rep):
            c, base = cells[k], rep.rows.get("A", {}).get(k)
            delta = c.mean - base.mean if base is not None and base.n and c.n else float("nan")
            w.writerow([v, k, c.n, c.mean, c.std, c.ci95, delta, int(v in _best(rep, k))])
    for group in (rep.kinds, rep.diagnostics):
        for v, cells in sorted(group.items()):
            for k, c in sorted(cells.items()):
                w.writerow([v, k, c.n, c.mean, c.std, c.ci95, float("nan"), 0])
    return buf.getvalue()


def to_latex(rep: Report) -> str:
    cols = _columns(rep)
    esc = lambda s: s.replace("%", r"\%").replace("α", r"$\alpha$").replace("²", r"$^2$").replace("±", r"$\pm$")
    lines = [r"\begin{tabular}{l" + "c" * len(cols) + "}", r"\toprule",
             "Model & " + " & ".join(esc(METRICS[k][0]) for k in cols) + r" \\", r"\midrule"]
    for v, cells in sorted(rep.rows.items()):
        vals = []
        for k in cols:
            c = cells[k]
            s = (f"{c.mean:.3f} $\\pm$ {c.std:.3f}" if c.n > 1 else f"{c.mean:.3f}") if c.n else "--"
            vals.append(f"\\textbf{{{s}}}" if v in _best(rep, k) else s)
        lines.append(f"{v} & " + " & ".join(vals) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def bar_chart(rep: Report, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = _columns(rep)
    fig, axes = plt.subplots(1, max(1, len(cols)), figsize=(2.2 * max(1, len(cols)), 2.6), squeeze=False)
    variants = sorted(rep.rows)
    for ax, k in zip(axes[0], cols):
        means = [rep.rows[v][k].mean if rep.rows[v][k].n else 0.0 for v in variants]
        stds = [rep.rows[v][k].std for v in variants]
        ax.bar(variants, means, yerr=stds, capsize=3, color="#4c72b0")
        ax.set_title(METRICS[k][0], fontsize=8)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


CLAIMS = Path(__file__).resolve().parents[2] / "conf" / "claims" / "paper.yaml"


def claims(store, rep: Report, config: Path = CLAIMS):
    """The claims' verdicts over the sweep's finished runs (their per-sample test metrics), or None when the
    sweep has fewer than two variants with samples."""
    from ablate.sweep.claims import evaluate_claims, load_config
    from ablate.sweep.samples import read_samples
    from ablate.world import KINDS

    runs: dict[str, dict[int, dict]] = {}
    for r in rep.runs:
        if r["status"] == "FINISHED" and r["seed"] is not None:
            x = read_samples(store, r["source_id"])
            if x is not None:
                runs.setdefault(r["variant"], {})[int(r["seed"])] = x
    if len(runs) < 2:
        return None
    cfg = load_config(config)
    return cfg, evaluate_claims(runs, cfg, KINDS)


def write_report(store, parent_id: str, out_root: Path, html: bool = True) -> Report:
    """Collect, format, write under out_root/<parent>/ (with the HTML page unless html=False) and log to
    the parent run's report/."""
    from ablate.sweep import claims as claims_md

    rep = collect(store, parent_id)
    verdicts = claims(store, rep)
    if verdicts is not None:
        rep.claims = claims_md.markdown(verdicts[1], verdicts[0])
    rep.markdown = markdown(rep)
    out = Path(out_root).absolute() / parent_id
    out.mkdir(parents=True, exist_ok=True)
    rep.paths = {"md": out / "report.md", "csv": out / "report.csv", "tex": out / "report.tex", "png": out / "fig6.png"}
    rep.paths["md"].write_text(rep.markdown + "\n")
    if rep.claims:
        rep.paths["claims"] = out / "claims.md"
        rep.paths["claims"].write_text(rep.claims + "\n")
    rep.paths["csv"].write_text(to_csv(rep))
    rep.paths["tex"].write_text(to_latex(rep))
    if rep.rows:
        bar_chart(rep, rep.paths["png"])
    if html:
        import time

        from ablate.sweep.html import write_html

        t0 = time.perf_counter()
        rep.paths["html"] = write_html(store, rep, parent_id, out)
        store.client.log_metric(parent_id, "time.report_html_s", time.perf_counter() - t0)
    for p in rep.paths.values():
        if p.exists():
            store.client.log_artifact(parent_id, str(p), "report")
    return rep


def write_results(store, parent: str, path: Path, reports: Path) -> int:
    """docs/results.md from a sweep: the table, Fig. 6, the claims, per-kind lift, panel overlays, the recipe,
    the git commit and the configs' hashes. Figures go to <path's folder>/results/."""
    import hashlib
    import shutil
    import tempfile

    from ablate.sweep.html import fetch

    rep = write_report(store, parent, reports, html=False)
    if not rep.rows:
        print(f"ablate-report: error: sweep {parent} has no finished runs", file=sys.stderr)
        return 2
    figs = path.parent / "results"
    if figs.exists():
        shutil.rmtree(figs)
    figs.mkdir(parents=True)
    shutil.copy(rep.paths["png"], figs / "fig6.png")
    run = store.client.get_run(parent)
    hashes = sorted({r.data.tags.get("ablate.config_hash", "") for r in store.client.search_runs(
        [store.experiment_id], f"tags.mlflow.parentRunId = '{parent}'", max_results=5000)})
    panels = []
    with tempfile.TemporaryDirectory() as tmp:
        for v, folder in sorted(fetch(store, rep, Path(tmp)).items()):
            if (folder / "gallery.png").exists():
                shutil.copy(folder / "gallery.png", figs / f"panel-{v}.png")
                panels.append(f"**{v}**\n\n![panel of {v}](results/panel-{v}.png)")
    recipe = path.parent / "recipe.md"
    lines = [
        "# Results: the A–F ablation on the procedural world", "",
        f"Generated by `ablate-report --results {path}` from the sweep `ablate-train {run.data.tags.get('ablate.overrides', '')}` "
        f"(parent run `{parent}`), git commit `{run.data.tags.get('ablate.git_commit', '?')}`, "
        f"{len(hashes)} configurations, sweep hash `{hashlib.sha256(' '.join(hashes).encode()).hexdigest()[:16]}` "
        f"(the configs' hashes, `ablate.config_hash` on each run: {', '.join(h[:8] for h in hashes)}).",
        "", f"Wall time of the sweep: {_wall_minutes(run):.1f} min.", "",
        "## The table (test split)", "", rep.markdown, "",
        "## Fig. 6", "", "![Fig. 6](results/fig6.png)", "",
        "## Panel overlays (the same scenes for every variant)", "",
        "White: the 50 % and 90 % attention-mass contours; cyan: the expert's true cause; green: the expert's plan; "
        "red: the model's.", "", *panels, "",
        "## The recipe", "",
        f"The recipe's own ablation is in [recipe.md](recipe.md)." if recipe.exists() else "No recipe table yet.", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    print(f"written: {path} and {figs}/")
    return 0


def _wall_minutes(run) -> float:
    end = run.info.end_time or run.info.start_time
    return (end - run.info.start_time) / 60000


def write_recipe(store, parents: list[str], path: Path) -> int:
    """The recipe's table from one or more recipe sweeps (their cells pooled: e.g. every lever on A, a few on F)."""
    from ablate.sweep import recipe

    cells: dict = {}
    for parent in parents:
        for key, metrics in recipe.collect(store, parent).items():
            for k, xs in metrics.items():
                cells.setdefault(key, {}).setdefault(k, []).extend(xs)
    if not cells:
        print(f"ablate-report: error: sweep(s) {', '.join(parents)} have no finished runs to tabulate", file=sys.stderr)
        return 2
    sweeps = []
    for parent in parents:
        run = store.client.get_run(parent)
        sweeps.append(f"`ablate-train {run.data.tags.get('ablate.overrides', '')}` (parent run `{parent}`, git commit "
                      f"`{run.data.tags.get('ablate.git_commit', '?')}`)")
    text = "\n".join([
        "# The recipe's own ablation", "",
        f"Generated by `ablate-report --recipe {path}{''.join(' --parent ' + p for p in parents)}` from "
        + "; ".join(sweeps) + ". Each lever is the configured recipe (conf/) with one change "
        "(conf/recipe/<lever>.yaml); a lever that does not help stays off.", "", recipe.table(cells), ""])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    from ablate.tracking import TrackingConfig, TrackingError, open_store

    ap = argparse.ArgumentParser(prog="ablate-report", description="The comparison table of a sweep.")
    ap.add_argument("--parent", action="append", help="the sweep's parent run id (default: the latest sweep); "
                    "--recipe takes several")
    ap.add_argument("--experiment", default="ablate")
    ap.add_argument("--root", default="runs", help="tracking.root of the sweep")
    ap.add_argument("--uri", default=None, help="tracking.uri, when the sweep logged to a server")
    ap.add_argument("--claims", action="store_true", help="print only the claims table (the paper's findings as "
                    "verdicts, conf/claims/paper.yaml); every report with two or more variants has it")
    ap.add_argument("--results", metavar="PATH", help="write the results document of a sweep (docs/results.md: the "
                    "table, Fig. 6, claims, per-kind lift, panels, commit) to PATH, its figures beside it")
    ap.add_argument("--recipe", metavar="PATH", help="write the recipe's ablation table of a recipe sweep "
                    "(`ablate-train -m experiment=recipe`) to PATH, Markdown, with the command and commit")
    ap.add_argument("--html", action="store_true", help="also write the sweep's page (index.html: tables, galleries, "
                    "counterfactuals, failure cases); a sweep writes it when it ends")
    args = ap.parse_args(argv)
    try:
        store = open_store(TrackingConfig(uri=args.uri, root=args.root, experiment=args.experiment))
        parents = args.parent or []
        parent = parents[0] if parents else None
        if parent is None:
            sweeps = store.client.search_runs([store.experiment_id], "tags.`ablate.role` = 'sweep'",
                                              order_by=["attributes.start_time DESC"], max_results=1)
            if not sweeps:
                raise TrackingError(f"no sweep in experiment {args.experiment!r}; run `ablate-train -m ...` first")
            parent = sweeps[0].info.run_id
        if args.recipe:
            return write_recipe(store, parents or [parent], Path(args.recipe))
        if args.results:
            return write_results(store, parent, Path(args.results), Path(args.root) / "reports")
        rep = write_report(store, parent, Path(args.root) / "reports", html=args.html)
    except TrackingError as err:
        print(f"ablate-report: error: {err}", file=sys.stderr)
        return 2
    if args.claims:
        print(rep.claims or "no claims: the sweep needs two or more variants with per-sample test metrics")
        return 0 if rep.claims else 1
    print(rep.markdown)
    print(f"\nwritten: {', '.join(str(p) for p in rep.paths.values() if p.exists())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
