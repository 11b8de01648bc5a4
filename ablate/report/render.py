"""The comparison table of a sweep: per variant, mean +- std and a 95 % interval over seeds, the delta
against A, the best value per column marked; Markdown, CSV, LaTeX and a Fig.-6-style bar chart."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from ablate import tracking
from ablate.report.table import METRICS, Report, best, by_kind, closed_loop, collect, columns, diagnostics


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
    commits = rep.commits()
    if commits:
        same = {c for cs in commits.values() for c in cs}
        text += ("\n\ncomputed by commit " + ", ".join(sorted(same)) if len(same) == 1 else
                 "\n\ncomputed by commits (per row): " + "; ".join(f"{v} {', '.join(cs)}" for v, cs in sorted(commits.items())))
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


def claims_file(bundle) -> Path:
    """The claims a bundle is judged by: its study's own file, else conf/claims/paper.yaml."""
    return CLAIMS.parents[2] / bundle.study["claims"] if bundle.study.get("claims") else CLAIMS


class MixedCode(ValueError):
    """The runs a table's claims would pair were computed by different versions of the code."""


def claims(bundle, config: Path | None = None, any_code: bool = False):
    """The claims' verdicts over a results bundle's finished runs (their per-sample test metrics; a study's looks,
    max_seeds and claims file where the bundle is a study's), or None when it has fewer than two configurations
    with samples. Runs of different computing code (ablate.code_digest) are paired only with any_code (or a study's
    any_code): else MixedCode."""
    from ablate.report.claims import evaluate_claims, load_config
    from ablate.world import KINDS

    runs = bundle.by_label()
    if len(runs) < 2:
        return None
    used = [r for r in bundle.finished() if r["variant"] in runs]
    codes = sorted({r.get("code", "unknown") for r in used})
    if len(codes) > 1 and not (any_code or bundle.study.get("any_code")):
        commits = sorted({r["commit"][:12] for r in used})
        raise MixedCode(f"the runs were computed by {len(codes)} versions of the code (digests {', '.join(codes)}; "
                        f"commits {', '.join(commits)}); the claims pair runs of one version: `ablate-report "
                        "--any-code` (a study: any_code=true) pairs them anyway")
    cfg = load_config(config or claims_file(bundle))
    return cfg, evaluate_claims(runs, cfg, KINDS, bundle.looks or None, bundle.study.get("max_seeds"),
                                bundle.cpu_minutes())


def render(rep: Report, bundle, any_code: bool = False) -> Report:
    """The claims and the Markdown of a table model, from the bundle of its runs."""
    from ablate.report import claims as claims_md
    from ablate.report.bundle import study_note

    try:
        verdicts = claims(bundle, any_code=any_code)
    except MixedCode as err:
        rep.claims, verdicts = f"Not computed: {err}.", None
    if verdicts is not None:
        rep.claims = claims_md.markdown(verdicts[1], verdicts[0], study_note(bundle))
    rep.markdown = markdown(rep)
    return rep


def write_files(rep: Report, out: Path) -> Report:
    """report.md, claims.md, report.csv, report.tex and fig6.png under `out`."""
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
    return rep


def write_report(store, parent_id: str, out_root: Path, html: bool = True) -> Report:
    """Collect, format, write under out_root/<parent>/ (with the HTML page unless html=False) and log to
    the parent run's report/."""
    from ablate.report.bundle import export

    rep = render(collect(store, parent_id), export(store, [parent_id]))
    out = Path(out_root).absolute() / parent_id
    write_files(rep, out)
    if html:
        import time

        from ablate.report.html import write_html

        t0 = time.perf_counter()
        rep.paths["html"] = write_html(store, rep, parent_id, out)
        tracking.add_to_run(store, parent_id, {"time.report_html_s": time.perf_counter() - t0})
    tracking.add_to_run(store, parent_id, files=[p for p in rep.paths.values() if p.exists()], folder="report")
    return rep
