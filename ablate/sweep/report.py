"""The comparison table of a sweep: per variant, mean +- std and a 95 % interval over seeds, the delta
against A, the best value per column marked; Markdown, CSV, LaTeX and a Fig.-6-style bar chart."""

from __future__ import annotations

import argparse
import csv
import io
import math
import statistics
import sys
from dataclasses import dataclass, field
from pathlib import Path

# metric key in MLflow -> (column, lower is better; None: no direction, nothing marked)
METRICS = {
    "test.ade": ("ADE (m)", True),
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
BY_KIND = ("test.cause_lift", "test.cause_hit")  # also reported per scenario kind: test.cause_lift.<kind>
# two-sided 95 % Student t quantiles by degrees of freedom
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
       15: 2.131, 20: 2.086, 30: 2.042}


def t95(dof: int) -> float:
    return T95.get(dof) or next((v for k, v in sorted(T95.items()) if k >= dof), 1.96)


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
    markdown: str = ""
    paths: dict[str, Path] = field(default_factory=dict)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.runs if r["status"] != "FINISHED"]


def collect(store, parent_id: str) -> Report:
    runs = store.client.search_runs([store.experiment_id], f"tags.mlflow.parentRunId = '{parent_id}'", max_results=5000)
    rows: dict[str, dict[str, Cell]] = {}
    kinds: dict[str, dict[str, Cell]] = {}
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
    return Report(rows, info, kinds)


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
            s = f"{c.mean:.3f} ± {c.std:.3f}"
            if base is not None and v != "A" and base[k].n:
                s += f" (Δ {c.mean - base[k].mean:+.3f})"
            parts.append(f"**{s}**" if v in _best(rep, k) else s)
        n = max((c.n for c in cells.values()), default=0)
        out.append(f"| {v} | {n} | " + " | ".join(parts) + " |")
    text = "\n".join(out)
    text += "\n\nmean ± std over seeds (Δ against A); bold: the best per column; 95 % intervals in the CSV."
    if rep.kinds:
        text += "\n\n" + by_kind(rep)
    if rep.failed:
        text += "\n\nfailed runs:\n" + "\n".join(f"- {r['name']} ({r['status']}): {r['error'][:200]}" for r in rep.failed)
    return text


def kind_names(rep: Report) -> list[str]:
    return sorted({k.split(".")[-1] for cells in rep.kinds.values() for k in cells})


def by_kind(rep: Report) -> str:
    """Attention on the true cause per scenario kind: lift (hit rate), mean over seeds."""
    kinds = kind_names(rep)
    out = ["attention on the cause per scenario kind: lift (hit rate), test split", "",
           "| variant | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
    for v, cells in sorted(rep.kinds.items()):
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
    for v, cells in sorted(rep.kinds.items()):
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
            s = f"{c.mean:.3f} $\\pm$ {c.std:.3f}" if c.n else "--"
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


def write_report(store, parent_id: str, out_root: Path, html: bool = True) -> Report:
    """Collect, format, write under out_root/<parent>/ (with the HTML page unless html=False) and log to
    the parent run's report/."""
    rep = collect(store, parent_id)
    rep.markdown = markdown(rep)
    out = Path(out_root).absolute() / parent_id
    out.mkdir(parents=True, exist_ok=True)
    rep.paths = {"md": out / "report.md", "csv": out / "report.csv", "tex": out / "report.tex", "png": out / "fig6.png"}
    rep.paths["md"].write_text(rep.markdown + "\n")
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


def main(argv: list[str] | None = None) -> int:
    from ablate.tracking import TrackingConfig, TrackingError, open_store

    ap = argparse.ArgumentParser(prog="ablate-report", description="The comparison table of a sweep.")
    ap.add_argument("--parent", help="the sweep's parent run id (default: the latest sweep)")
    ap.add_argument("--experiment", default="ablate")
    ap.add_argument("--root", default="runs", help="tracking.root of the sweep")
    ap.add_argument("--uri", default=None, help="tracking.uri, when the sweep logged to a server")
    ap.add_argument("--html", action="store_true", help="also write the sweep's page (index.html: tables, galleries, "
                    "counterfactuals, failure cases); a sweep writes it when it ends")
    args = ap.parse_args(argv)
    try:
        store = open_store(TrackingConfig(uri=args.uri, root=args.root, experiment=args.experiment))
        parent = args.parent
        if parent is None:
            sweeps = store.client.search_runs([store.experiment_id], "tags.`ablate.role` = 'sweep'",
                                              order_by=["attributes.start_time DESC"], max_results=1)
            if not sweeps:
                raise TrackingError(f"no sweep in experiment {args.experiment!r}; run `ablate-train -m ...` first")
            parent = sweeps[0].info.run_id
        rep = write_report(store, parent, Path(args.root) / "reports", html=args.html)
    except TrackingError as err:
        print(f"ablate-report: error: {err}", file=sys.stderr)
        return 2
    print(rep.markdown)
    print(f"\nwritten: {', '.join(str(p) for p in rep.paths.values() if p.exists())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
