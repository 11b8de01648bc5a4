"""The comparison table of a sweep: per configuration, mean +- std and a 95 % interval over seeds, the delta
against A (or the first row), the best value per column marked; Markdown, CSV, booktabs LaTeX, the paper's Fig. 6
and a chart of every column."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from ablate import tracking
from ablate.report.table import (
    FIG6,
    METRICS,
    Report,
    best,
    by_kind,
    caption,
    cell,
    closed_loop,
    collect,
    columns,
    diagnostics,
    explains,
    from_logs,
    label_of,
    pick,
    seeds,
    slug,
)


def markdown(rep: Report, names=None) -> str:
    cols = pick(rep, names)
    out = ["| configuration | n | " + " | ".join(METRICS[k][0] for k in cols) + " |", "|---|---|" + "---|" * len(cols)]
    for v in sorted(rep.rows):
        out.append(f"| {v} | {seeds(rep, v)} | " + " | ".join(cell(rep, v, k) for k in cols) + " |")
    text = "\n".join(out)
    text += "\n\n" + caption(rep)
    text += ("ADE / CV: against constant velocity on the same samples; decision: samples where the expert's plan "
             "departs from constant velocity by more than 1 m, rest: the others. Every column: the CSV, the page, "
             "`ablate-report --columns all`.")
    commits = rep.commits()
    if commits:
        same = {c for cs in commits.values() for c in cs}
        text += ("\n\ncomputed by commit " + ", ".join(sorted(same)) if len(same) == 1 else
                 "\n\ncomputed by commits (per row): " + "; ".join(f"{v} {', '.join(cs)}" for v, cs in sorted(commits.items())))
    if rep.diagnostics:
        text += "\n\n" + diagnostics(rep)
    if rep.kinds:
        text += "\n\n" + by_kind(rep)
    if explained := explains(rep):
        text += "\n\n" + explained
    if rep.faith_kinds:
        text += "\n\n" + rep.faith_kinds
    if rep.stability:
        text += "\n\n" + rep.stability
    if rep.closed:
        text += "\n\n" + closed_loop(rep)
    if rep.claims:
        text += "\n\nclaims of the paper (and ours), test split\n\n" + rep.claims
    if rep.failed:
        text += "\n\nunfinished runs (FAILED, KILLED or still RUNNING):\n" + "\n".join(f"- {r['name']} ({r['status']}): {r['error'][:200]}" for r in rep.failed)
    return text


def to_csv(rep: Report) -> str:
    """Every cell of every table: mean, std, the 95 % interval, the Δ against the base row (named), the best."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["config", "metric", "n", "mean", "std", "ci95", "delta", "delta_against", "best"])
    base = rep.base
    for v, cells in sorted(rep.rows.items()):
        for k in columns(rep):
            c, b = cells[k], rep.rows[base][k] if base is not None else None
            delta = c.mean - b.mean if b is not None and b.n and c.n else float("nan")
            w.writerow([v, k, c.n, c.mean, c.std, c.ci95, delta, base, int(v in best(rep, k))])
    for group in (rep.kinds, rep.diagnostics, {w: {f"closed_loop.{k}": c for k, c in cells.items()} for w, cells in rep.closed.items()}):
        for v, cells in sorted(group.items()):
            for k, c in sorted(cells.items()):
                w.writerow([v, k, c.n, c.mean, c.std, c.ci95, float("nan"), "", 0])
    return buf.getvalue()


def _tex(s: str) -> str:
    return (s.replace("%", r"\%").replace("α", r"$\alpha$").replace("²", r"$^2$").replace("±", r"$\pm$")
            .replace("·", r"$\cdot$").replace("_", r"\_"))


def to_latex(rep: Report, names=None) -> str:
    """A booktabs table (\\usepackage{booktabs}): the compact columns (or `names`), mean ± std, the best bold."""
    cols = pick(rep, names)
    lines = [r"\begin{tabular}{l" + "c" * len(cols) + "}", r"\toprule",
             "Model & " + " & ".join(_tex(METRICS[k][0]) for k in cols) + r" \\", r"\midrule"]
    for v in sorted(rep.rows):
        lines.append(f"{_tex(v)} & " + " & ".join(cell(rep, v, k, "latex") for k in cols) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def figure(rep: Report, cols: list[str], ncols: int, width: float, height: float):
    """Bars per column, one colour per row, error bars the 95 % interval over seeds (none for one seed), "n/a"
    where a row has no value: a matplotlib figure, for `fig6` and `bar_chart` to save."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nrows = math.ceil(max(1, len(cols)) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False)
    rows = sorted(rep.rows)
    palette = plt.get_cmap("tab10")
    for i, ax in enumerate(axes.flat):
        if i >= len(cols):
            ax.set_axis_off()
            continue
        k = cols[i]
        cells = [rep.rows[v][k] for v in rows]
        x = list(range(len(rows)))
        means = [c.mean if c.n else 0.0 for c in cells]
        err = [c.ci95 if c.n > 1 else 0.0 for c in cells]
        ax.bar(x, means, yerr=err, capsize=3, color=[palette(j % 10) for j in x])
        top = max([m + e for m, e in zip(means, err) if m] or [1.0])
        for j, c in zip(x, cells):
            if not c.n:  # a variant without attention: no bar that reads as 0
                ax.text(j, top * 0.02, "n/a", ha="center", va="bottom", fontsize=7, color="#666")
        long = max(map(len, rows)) > 2
        ax.set_xticks(x, rows, rotation=30 if long else 0, ha="right" if long else "center")
        ax.set_title(METRICS[k][0], fontsize=8)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    return fig


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig6(rep: Report, path: Path) -> Path:
    """The paper's Fig. 6: ADE, FDE, collision and attention entropy side by side, one colour per configuration,
    error bars the 95 % interval over seeds, "n/a" where a configuration has no attention."""
    return _save(figure(rep, list(FIG6), ncols=len(FIG6), width=2.6, height=2.4), path)


def bar_chart(rep: Report, path: Path) -> Path:
    """Every column of the table as a bar chart (beside Fig. 6)."""
    cols = columns(rep)
    return _save(figure(rep, cols, ncols=min(4, max(1, len(cols))), width=2.4, height=2.1), path)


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
    from ablate.data.config import SAMPLE_KINDS as KINDS
    from ablate.report.claims import evaluate_claims, load_config

    runs = bundle.by_label()
    if len(runs) < 2:
        return None
    used = [r for r in bundle.finished() if label_of(r) in runs]
    codes = sorted({r.get("code", "unknown") for r in used})
    if len(codes) > 1 and not (any_code or bundle.study.get("any_code")):
        commits = sorted({r["commit"][:12] for r in used})
        raise MixedCode(f"the runs were computed by {len(codes)} versions of the code (digests {', '.join(codes)}; "
                        f"commits {', '.join(commits)}); the claims pair runs of one version: `ablate-report "
                        "--any-code` (a study: any_code=true) pairs them anyway")
    cfg = load_config(config or claims_file(bundle))
    logs = {label_of(r) for r in used if from_logs(r)}
    return cfg, evaluate_claims(runs, cfg, KINDS, bundle.looks or None, bundle.study.get("max_seeds"),
                                bundle.cpu_minutes(), logs=logs)


def stability(bundle) -> str:
    """Per configuration with attention: the rank correlation (Spearman, per map, averaged) between the attention
    maps of every two of its seeds on the same test scenes (the first MAPS_KEPT, paired by scene seed): do two seeds
    of one variant look at the same places? "" where no configuration has two seeds with maps."""
    import itertools

    import numpy as np

    from ablate.interpret.faithful import rank_correlation

    rows = []
    for label, by_seed in sorted(bundle.by_label().items()):
        kept = {s: x for s, x in by_seed.items() if "attention_map" in x}
        rhos = []
        for (_, a), (_, b) in itertools.combinations(sorted(kept.items()), 2):
            sa = {int(sc): i for i, sc in enumerate(a["scene"][: len(a["attention_map"])])}
            pairs = [(sa[int(sc)], j) for j, sc in enumerate(b["scene"][: len(b["attention_map"])]) if int(sc) in sa]
            if pairs:
                ia, ib = (list(t) for t in zip(*pairs))
                rhos.append(float(rank_correlation(a["attention_map"][ia].astype(np.float32),
                                                   b["attention_map"][ib].astype(np.float32)).mean()))
        if rhos:
            rows.append(f"| {label} | {len(kept)} | {len(rhos)} | {np.mean(rhos):.3f} | {min(rhos):.3f}–{max(rhos):.3f} |")
    if not rows:
        return ""
    return "\n".join(["attention across seeds: Spearman's ρ between two seeds' maps of the same test scenes (per map, "
                      "averaged; 1: they rank the cells alike)", "",
                      "| configuration | seeds | seed pairs | mean ρ | range |", "|---|---|---|---|---|", *rows])


def faithfulness_by_kind(bundle) -> str:
    """Per configuration and scenario kind: faithfulness (the plan's change with the attended element deleted, minus
    an unattended control's; `faith_gain_m` per deletion scene, `faith_kind` its kind), the mean over each run's
    scenes of that kind, then mean ± std over seeds. "" where no run deleted anything."""
    import numpy as np

    from ablate.data.config import SAMPLE_KINDS as KINDS

    per: dict[str, dict[str, list[float]]] = {}
    for label, by_seed in sorted(bundle.by_label().items()):
        for x in by_seed.values():
            if "faith_gain_m" not in x or not len(x["faith_gain_m"]):
                continue
            gain, kind = x["faith_gain_m"].astype(float), x["faith_kind"].astype(int)
            for i, name in enumerate(KINDS):
                ok = (kind == i) & np.isfinite(gain)
                if ok.any():
                    per.setdefault(label, {}).setdefault(name, []).append(float(gain[ok].mean()))
    if not per:
        return ""
    kinds = [k for k in KINDS if any(k in v for v in per.values())]

    def fmt(vals: list[float] | None) -> str:
        if not vals:
            return "–"
        return f"{np.mean(vals):+.3f}" + (f" ± {np.std(vals, ddof=1):.3f}" if len(vals) > 1 else "")

    return "\n".join(["faithfulness (m) per scenario kind, from the deletion scenes (mean over a run's scenes of the "
                      "kind, then over seeds; 0: deleting what the map points at moves the plan no more than deleting "
                      "something else)", "", "| configuration | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds),
                      *(f"| {v} | " + " | ".join(fmt(per[v].get(k)) for k in kinds) + " |" for v in sorted(per))])


def render(rep: Report, bundle, any_code: bool = False, names=None) -> Report:
    """The claims and the Markdown of a table model, from the bundle of its runs; `names`: its columns (`pick`)."""
    from ablate.report import claims as claims_md
    from ablate.report.bundle import study_note

    try:
        verdicts = claims(bundle, any_code=any_code)
    except MixedCode as err:
        rep.claims, verdicts = f"Not computed: {err}.", None
    if verdicts is not None:
        rep.claims = claims_md.markdown(verdicts[1], verdicts[0], study_note(bundle))
    rep.stability = stability(bundle)
    rep.faith_kinds = faithfulness_by_kind(bundle)
    rep.shown = names
    rep.markdown = markdown(rep, names)
    return rep


def write_files(rep: Report, out: Path) -> Report:
    """report.md, claims.md, report.csv, report.tex (booktabs), fig6.png (the paper's layout) and chart.png (every
    column) under `out`; the Markdown's and the LaTeX's columns are the report's (`render`'s names)."""
    out.mkdir(parents=True, exist_ok=True)
    rep.paths = {"md": out / "report.md", "csv": out / "report.csv", "tex": out / "report.tex", "png": out / "fig6.png",
                 "chart": out / "chart.png"}
    rep.paths["md"].write_text(rep.markdown + "\n")
    if rep.claims:
        rep.paths["claims"] = out / "claims.md"
        rep.paths["claims"].write_text(rep.claims + "\n")
    rep.paths["csv"].write_text(to_csv(rep))
    rep.paths["tex"].write_text(to_latex(rep, rep.shown))
    if rep.rows:
        fig6(rep, rep.paths["png"])
        bar_chart(rep, rep.paths["chart"])
    return rep


def write_report(store, parent_id: str, out_root: Path, html: bool = True, names=None) -> Report:
    """Collect, format, write under out_root/<parent>/ (with the HTML page unless html=False) and log to
    the parent run's report/; `names`: the Markdown's and the LaTeX's columns (`pick`)."""
    from ablate.report.bundle import export

    rep = collect(store, parent_id)
    pick(rep, names)  # an unknown column fails before anything is written
    rep = render(rep, export(store, [parent_id]), names=names)
    out = Path(out_root).absolute() / parent_id
    write_files(rep, out)
    if html:
        import time

        from ablate.report.html import write_html

        t0 = time.perf_counter()
        rep.paths["html"] = write_html(store, rep, parent_id, out)
        tracking.add_to_run(store, parent_id, {"time.report_html_s": time.perf_counter() - t0})
    tracking.add_to_run(store, parent_id, headline(rep))
    tracking.add_to_run(store, parent_id, files=[p for p in rep.paths.values() if p.exists()], folder="report")
    return rep


def headline(rep: Report) -> dict[str, float]:
    """The parent run's metrics: per configuration, the mean over seeds of each compact column
    (`B-attention-atrous/test.ade`), so that the MLflow UI's runs table and compare view show the sweep's table."""
    return {f"{slug(v)}/{k}": cells[k].mean for v, cells in rep.rows.items() for k in pick(rep) if cells[k].n}
