"""The comparison table of a sweep: per variant, mean +- std and a 95 % interval over seeds, the delta
against A, the best value per column marked; Markdown, CSV, LaTeX and a Fig.-6-style bar chart."""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from pathlib import Path

from ablate.sweep.table import METRICS, Report, best, by_kind, closed_loop, collect, columns, diagnostics


def markdown(rep: Report) -> str:
    cols = columns(rep)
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
            parts.append(f"**{s}**" if v in best(rep, k) else s)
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
    if rep.closed:
        text += "\n\n" + closed_loop(rep)
    if rep.claims:
        text += "\n\nclaims of the paper (and ours), test split\n\n" + rep.claims
    if rep.failed:
        text += "\n\nunfinished runs (FAILED, KILLED or still RUNNING):\n" + "\n".join(f"- {r['name']} ({r['status']}): {r['error'][:200]}" for r in rep.failed)
    return text


def to_csv(rep: Report) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["variant", "metric", "n", "mean", "std", "ci95", "delta_vs_A", "best"])
    for v, cells in sorted(rep.rows.items()):
        for k in columns(rep):
            c, base = cells[k], rep.rows.get("A", {}).get(k)
            delta = c.mean - base.mean if base is not None and base.n and c.n else float("nan")
            w.writerow([v, k, c.n, c.mean, c.std, c.ci95, delta, int(v in best(rep, k))])
    for group in (rep.kinds, rep.diagnostics, {w: {f"closed_loop.{k}": c for k, c in cells.items()} for w, cells in rep.closed.items()}):
        for v, cells in sorted(group.items()):
            for k, c in sorted(cells.items()):
                w.writerow([v, k, c.n, c.mean, c.std, c.ci95, float("nan"), 0])
    return buf.getvalue()


def to_latex(rep: Report) -> str:
    cols = columns(rep)
    esc = lambda s: s.replace("%", r"\%").replace("α", r"$\alpha$").replace("²", r"$^2$").replace("±", r"$\pm$")
    lines = [r"\begin{tabular}{l" + "c" * len(cols) + "}", r"\toprule",
             "Model & " + " & ".join(esc(METRICS[k][0]) for k in cols) + r" \\", r"\midrule"]
    for v, cells in sorted(rep.rows.items()):
        vals = []
        for k in cols:
            c = cells[k]
            s = (f"{c.mean:.3f} $\\pm$ {c.std:.3f}" if c.n > 1 else f"{c.mean:.3f}") if c.n else "--"
            vals.append(f"\\textbf{{{s}}}" if v in best(rep, k) else s)
        lines.append(f"{v} & " + " & ".join(vals) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def bar_chart(rep: Report, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = columns(rep)  # METRICS' order: the headline metrics (ADE, ADE / CV, FDE, collision) first
    ncols = min(4, max(1, len(cols)))  # a grid that fits a page, not a strip of every panel
    nrows = math.ceil(max(1, len(cols)) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.4 * ncols, 2.1 * nrows), squeeze=False)
    variants = sorted(rep.rows)
    for i, ax in enumerate(axes.flat):
        if i >= len(cols):
            ax.set_axis_off()
            continue
        k = cols[i]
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


LOCATIONS = ("tracking.root", "tracking.uri", "data.root", "hydra.sweep.dir", "hydra.run.dir")  # where, not what


def _command(run) -> str:
    """The sweep's command line as its parent run recorded it, for a reader to rerun from their own clone: absolute
    paths inside this checkout written relative to it, and a path elsewhere (a store or cache on another disk: it
    says where the sweep wrote, not what it computed) left out."""
    root = Path(__file__).resolve().parents[2]
    out = []
    for o in run.data.tags.get("ablate.overrides", "").split():
        key, eq, value = o.partition("=")
        if eq and value.startswith("/"):
            path = Path(value).resolve()
            if path.is_relative_to(root):
                value = str(path.relative_to(root))
            elif key.lstrip("+") in LOCATIONS:
                continue
        out.append(f"{key}{eq}{value}")
    return "ablate-train " + " ".join(out)


def _report_command(root: str) -> str:
    return "ablate-report" + ("" if root == "runs" else f" --root {root}")


def write_results(store, parent: str, path: Path, reports: Path, root: str = "runs") -> int:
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
        f"Generated by `{_report_command(root)} --results {path}` from the sweep `{_command(run)}` "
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
        "The recipe's own ablation is in [recipe.md](recipe.md)." if recipe.exists() else "No recipe table yet.", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    print(f"written: {path} and {figs}/")
    return 0


def _wall_minutes(run) -> float:
    end = run.info.end_time or run.info.start_time
    return (end - run.info.start_time) / 60000


def write_recipe(store, parents: list[str], path: Path, root: str = "runs") -> int:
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
        sweeps.append(f"`{_command(run)}` (parent run `{parent}`, git commit "
                      f"`{run.data.tags.get('ablate.git_commit', '?')}`)")
    text = "\n".join([
        "# The recipe's own ablation", "",
        f"Generated by `{_report_command(root)} --recipe {path}"
        f"{''.join(' --parent ' + p for p in parents)}` from "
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
            return write_recipe(store, parents or [parent], Path(args.recipe), args.root)
        if args.results:
            return write_results(store, parent, Path(args.results), Path(args.root) / "reports", args.root)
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
