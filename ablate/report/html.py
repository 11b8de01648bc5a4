"""One self-contained HTML page per sweep: the table, the Fig.-6 chart, the attention histograms, every
variant's panel gallery on the same scenes side by side, attention over time, counterfactual pairs and
failure cases. Images are embedded (data: URIs), so the page opens from the MLflow UI or a mail attachment."""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ablate import tracking
from ablate.report.table import METRICS, Report, best, by_kind, cell, closed_loop, diagnostics, explains, pick, seeds

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.8em; border-bottom: 1px solid #ccc; }
body { max-width: 1340px; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; max-width: 100%; }
td, th { border: 1px solid #ddd; padding: 3px 6px; text-align: center; vertical-align: top; overflow-wrap: anywhere; }
th { background: #f3f3f3; } td.best { font-weight: bold; background: #eef6ee; }
table.gallery { table-layout: fixed; width: 100%; } table.gallery img { width: 100%; height: auto; }
img { display: block; max-width: 100%; height: auto; }
.row { display: flex; flex-wrap: wrap; gap: 6px; align-items: flex-start; }
figure { margin: 0 0 10px 0; } figure figcaption { font-size: 0.8em; color: #555; }
.strip { display: flex; flex-wrap: wrap; gap: 6px; align-items: flex-start; }
details > summary { cursor: pointer; font-weight: 600; margin: 0.6em 0; }
.note { color: #555; font-size: 0.85em; }
"""


def _uri(path: Path) -> str:
    """A data: URI; overlays (PNG) are re-encoded as JPEG to keep the page small, charts and GIFs stay."""
    data, mime = path.read_bytes(), {"png": "image/png", "gif": "image/gif"}[path.suffix[1:]]
    if path.suffix == ".png" and path.stat().st_size > 40_000:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)  # None: not a PNG it can read
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 88]) if img is not None else (False, None)
        if ok and buf is not None:
            data, mime = buf.tobytes(), "image/jpeg"
    return f"data:{mime};base64,{base64.b64encode(data).decode()}"


def _img(path: Path, alt: str, width: int | None = None) -> str:
    w = f' width="{width}"' if width else ""
    return f'<img src="{_uri(path)}" alt="{html.escape(alt)}"{w}>'


def _table(rep: Report, names=None) -> str:
    """The comparison table: the report's cells (table.cell), the best cell shaded."""
    cols = pick(rep, names)
    head = "".join(f"<th>{html.escape(METRICS[k][0])}</th>" for k in cols)
    rows = []
    for v in sorted(rep.rows):
        tds = "".join(f'<td class="best">{cell(rep, v, k, "html", delta=False)}</td>' if v in best(rep, k)
                      else f"<td>{cell(rep, v, k, 'html', delta=False)}</td>" for k in cols)
        rows.append(f"<tr><th>{html.escape(v)}</th><td>{seeds(rep, v)}</td>{tds}</tr>")
    return f"<table><tr><th>configuration</th><th>n</th>{head}</tr>{''.join(rows)}</table>"


def markdown_html(md: str) -> str:
    """Markdown text of the report (pipe tables, paragraphs, **bold**) -> HTML."""
    out: list[str] = []
    rows: list[list[str]] = []

    def inline(text: str) -> str:
        return re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", re.sub(r"`(.+?)`", r"<code>\1</code>", html.escape(text)))

    def flush() -> None:
        if rows:
            head, body = rows[0], [r for r in rows[1:] if not set("".join(r)) <= set("-: ")]
            out.append("<table><tr>" + "".join(f"<th>{inline(c)}</th>" for c in head) + "</tr>" +
                       "".join("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>" for r in body) + "</table>")
            rows.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
            continue
        flush()
        if line.strip():
            out.append(f"<p class='note'>{inline(line)}</p>")
    flush()
    return "".join(out)


def fetch(store, rep: Report, into: Path, folder: str = "interpret", chosen: dict[str, str] | None = None) -> dict[str, Path]:
    """Each variant's `folder` artifacts (its first finished seed that has them; a reused run's source) -> local
    folders. `chosen`, where given, takes each variant's run id (the run the folder came from)."""
    import os

    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    found: dict[str, Path] = {}
    for r in sorted(rep.runs, key=lambda r: (r["label"], str(r["seed"]))):
        if r["status"] != "FINISHED" or r["label"] in found:
            continue
        if folder not in tracking.artifact_names(store, r["source_id"]):
            continue
        dst = into / folder / f"row{len(found)}"  # a label ("B · attention=atrous") is no folder name
        dst.mkdir(parents=True, exist_ok=True)
        got = tracking.fetch_artifact(store, r["source_id"], folder, dst)
        if got is not None:
            found[r["label"]] = got
            if chosen is not None:
                chosen[r["label"]] = r["run_id"]
    return found


def histogram_chart(folders: dict[str, Path], path: Path) -> Path | None:
    """Every variant's attention-weight distribution in one chart (from its histogram.json)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {v: json.loads((f / "histogram.json").read_text()) for v, f in folders.items() if (f / "histogram.json").exists()}
    if not data:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 3.0))
    for v, h in sorted(data.items()):
        counts = np.array(h["attention"]["counts"], float)
        ax.stairs(counts / max(counts.sum(), 1), h["bins_log10"], label=f"{v} ({h['attention']['below_0.1']:.0%} < 0.1)")
    ax.axvline(0, color="k", lw=0.6, ls="--")
    ax.set_xlabel("log10(l·α)  (0 = uniform)", fontsize=8)
    ax.set_ylabel("share of cells", fontsize=8)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _gallery(folders: dict[str, Path], key: str) -> str:
    """Variants as rows, the panel's scenes as columns: the same scenes line up."""
    panels = {v: json.loads((f / "panel.json").read_text()) for v, f in folders.items() if (f / "panel.json").exists()}
    panels = {v: p for v, p in panels.items() if p and key in p[0]}
    if not panels:
        return '<p class="note">no variant has this attention.</p>'
    cols = max(panels.values(), key=len)
    head = "".join(f"<th>{html.escape(r['kind'])}<br>seed {r['seed']}</th>" for r in cols)
    rows = []
    for v, p in sorted(panels.items()):
        tds = "".join(f"<td>{_img(folders[v] / r[key], f'{v} {r[key]}')}</td>" for r in p)
        rows.append(f"<tr><th>{html.escape(v)}</th>{tds}</tr>")
    return f"<table class='gallery'><tr><th></th>{head}</tr>{''.join(rows)}</table>"


def _section(folders: dict[str, Path], name: str, files) -> str:
    parts = []
    for v, f in sorted(folders.items()):
        if not (f / name).exists():
            continue
        rows = json.loads((f / name).read_text())
        imgs = files(f, rows)
        if imgs:
            parts.append(f"<h3>{html.escape(v)}</h3><div class='row'>{''.join(imgs)}</div>")
    return "".join(parts) or '<p class="note">nothing to show.</p>'


def _figure(f: Path, gif: str, strip: str, caption: str = "") -> str:
    """A GIF beside its strip, both at their natural size (a strip stretched is a strip pixelated)."""
    cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
    return f"<figure><div class='strip'>{_img(f / gif, gif)}{_img(f / strip, strip)}</div>{cap}</figure>"


def _episodes(f: Path, rows: list[dict]) -> list[str]:
    return ["<div>" + "".join(_figure(f, r["gif"], r["png"]) for r in rows) + "</div>"]


def _drives(f: Path, rows: list[dict]) -> list[str]:
    """The closed-loop strips, the drives that broke the most rules first."""
    rows = sorted(rows, key=lambda r: (-len(r["broke"]) - bool(r["ended"]), r["kind"]))
    return ["<div>" + "".join(_figure(f, r["gif"], r["file"], f"{r['kind']}: " + (", ".join(r["broke"]) or "no rule broken")
                                      + (f"; ended: {r['ended']}" if r["ended"] else "")) for r in rows) + "</div>"]


def worst_drives(folders: dict[str, Path], n: int = 5) -> str:
    """Per variant, its n lowest-scoring closed-loop drives (from closed_loop/scenes.csv), as a Markdown table."""
    import csv

    out = ["| configuration | seed | kind | causes | ended | rules broken | progress | score |", "|---|---|---|---|---|---|---|---|"]
    for v, f in sorted(folders.items()):
        if not (f / "scenes.csv").exists():
            continue
        with open(f / "scenes.csv") as fh:
            rows = [r for r in csv.DictReader(fh) if r["policy"] not in ("expert", "cv")]
        for r in sorted(rows, key=lambda r: float(r["score"]))[:n]:
            broke = r.get("broke", "").replace("+", ", ") or "none"
            out.append(f"| {v} | {r['seed']} | {r['kind']} | {r['causes'] or 'road'} | {r['ended'] or '–'} | {broke} | "
                       f"{float(r['progress']):.2f} | {float(r['score']):.2f} |")
    return "\n".join(out) if len(out) > 2 else ""


def _pairs(f: Path, data: dict) -> list[str]:
    s = data.get("summary", {})
    note = (f"<p class='note'>{int(s.get('test.cf_pairs', 0))} pairs: mean JSD {s.get('test.cf_jsd', float('nan')):.3f}, "
            f"mass left {s.get('test.cf_mass_left', float('nan')):+.3f}, model moved {s.get('test.cf_traj_change_m', float('nan')):.2f} m, "
            f"expert moved {s.get('test.cf_expert_change_m', float('nan')):.2f} m</p>") if s else ""
    imgs = [_img(f / a, a, 160) + _img(f / b, b, 160) for p in data.get("pairs", []) if "files" in p for a, b in [p["files"]]]
    return [note + "<div class='row'>" + "".join(f"<div style='display:flex'>{x}</div>" for x in imgs) + "</div>"] if imgs else []


def _failures(f: Path, rows: list[dict]) -> list[str]:
    return [_img(f / r["file"], r["file"], 160) for r in rows]


def write_html(store, rep: Report, parent_id: str, out: Path) -> Path:
    """out/index.html for the sweep `parent_id`, written aside and renamed into place."""
    tmp = Path(tempfile.mkdtemp(prefix=".html-", dir=out))
    try:
        folders = fetch(store, rep, tmp)
        driven = fetch(store, rep, tmp, "closed_loop")
        parent = tracking.get_run(store, parent_id)
        hist = histogram_chart(folders, tmp / "histogram.png")
        fig6 = rep.paths.get("png")
        failed = "".join(f"<li>{html.escape(r['name'])} ({r['status']}): {html.escape(r['error'][:300])}</li>" for r in rep.failed)
        title = f"ablate: {parent.name or parent_id}"  # the sweep's name: its experiment (or "sweep") and its time
        chart = rep.paths.get("chart")
        body = [
            f"<h1>{html.escape(title)}</h1>",
            f"<p class='note'>parent run {parent_id}; {len(rep.runs)} runs; computed by "
            f"{html.escape('; '.join(f'{v} {chr(44).join(cs)}' for v, cs in sorted(rep.commits().items())) or '?')}; "
            f"overrides: {html.escape(parent.tags.get('ablate.overrides', ''))}</p>",
            "<h2>Comparison (test split, mean ± std over seeds)</h2>", _table(rep, rep.shown),
            "<details><summary>Every column</summary>" + _table(rep, "all") + "</details>",
            "<h2 id='claims'>Claims of the paper (and ours)</h2>",
            markdown_html(rep.claims) if rep.claims else "<p class='note'>claims need two or more configurations.</p>",
            "<h2>Fig. 6</h2>" + (_img(fig6, "fig6") if fig6 and fig6.exists() else "<p class='note'>no finished runs.</p>"),
            ("<details><summary>Every column as a chart</summary>" + _img(chart, "chart") + "</details>")
            if chart and chart.exists() else "",
            "<h2>Attention weights</h2>" + (_img(hist, "histogram") if hist else "<p class='note'>no attention maps.</p>"),
            "<h2>Attention on the panel (the same scenes for every configuration)</h2>",
            "<p class='note'>white: the 50 % and 90 % attention-mass contours; cyan: the expert's true cause; "
            "green dots: the expert's plan; red dots: the model's.</p>", _gallery(folders, "file"),
            "<h2>Object branch attention</h2>", _gallery(folders, "object_file"),
            "<h2>Why a driver is wrong: decoders, speed, top-1 per step</h2>",
            markdown_html(diagnostics(rep)) if rep.diagnostics else "<p class='note'>no diagnostics.</p>",
            "<h2>Per scenario kind: ADE / CV, and attention on the true cause (lift (hit rate))</h2>",
            markdown_html(by_kind(rep)) if rep.kinds else "<p class='note'>no per-kind metrics.</p>",
            "<h2>Attention that explains: faithfulness, the sanity check, trivial maps, seeds</h2>"
            + markdown_html(explained) if (explained := explains(rep)) else "",
            markdown_html(rep.faith_kinds) if rep.faith_kinds else "",
            markdown_html(rep.stability) if rep.stability else "",
            "<h2>Closed loop: each configuration drives the test scenes, the world reacts</h2>",
            markdown_html(closed_loop(rep)) if rep.closed else "<p class='note'>no closed-loop drives (closed_loop.enabled).</p>",
            "<h3>The worst drives (lowest score first)</h3>",
            markdown_html(worst) if (worst := worst_drives(driven)) else "<p class='note'>no closed-loop drives.</p>",
            "<details><summary>The drives: the panel scene of each kind, the most rules broken first</summary>"
            "<p class='note'>attention over the input rendered from the simulated state, cyan: what binds the expert "
            "at that step, red: where the ego then went, green: the expert's own drive.</p>"
            + _section(driven, "drives.json", _drives) + "</details>",
            "<h2>Attention over time</h2>", _section(folders, "episodes.json", _episodes),
            "<h2>Counterfactual pairs: the scene, and the scene without its cause</h2>",
            _section(folders, "counterfactual.json", _pairs),
            "<h2>Failure cases</h2>", _section(folders, "failures.json", _failures),
        ]
        if failed:
            body.append(f"<h2>Failed runs</h2><ul>{failed}</ul>")
        page = (f"<!doctype html><html lang='en'><head><meta charset='utf-8'><link rel='icon' href='data:,'><title>{html.escape(title)}</title>"
                f"<style>{STYLE}</style></head><body>{''.join(body)}</body></html>")
        (tmp / "index.html").write_text(page)
        final = out / "index.html"
        (tmp / "index.html").replace(final)
        return final
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
