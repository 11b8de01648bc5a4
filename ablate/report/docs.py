"""The documents generated from sweeps: docs/results.md (one `ablation` sweep: the table, Fig. 6, the claims,
per-kind lift, panel overlays, the recipe, the commit and the configs' hashes) and docs/recipe.md (the recipe's
own ablation), each with the command that reproduces it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ablate import tracking
from ablate.identity import LOCATIONS


def _command(run) -> str:
    return _command_of(run.tags.get("ablate.overrides", ""))


def _command_of(overrides: str) -> str:
    """A sweep's command line as its parent run recorded it, for a reader to rerun from their own clone: absolute
    paths inside this checkout written relative to it, and a path elsewhere (a store or cache on another disk: it
    says where the sweep wrote, not what it computed) left out."""
    root = Path(__file__).resolve().parents[2]
    out = []
    for o in overrides.split():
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
    """docs/results.md from one sweep (its runs exported as a bundle first: the same path as a study's)."""
    from ablate.report.bundle import export

    bundle = export(store, [parent])
    if not bundle.finished():
        print(f"ablate-report: error: sweep {parent} has no finished runs", file=sys.stderr)
        return 2
    run = tracking.get_run(store, parent)
    source = (f"`{_report_command(root)} --results {path}` from the sweep `{_command(run)}` (parent run `{parent}`, "
              f"wall time {_wall_minutes(run):.1f} min)")
    return _results(bundle, path, source, store)


def write_results_bundle(bundle, folder: Path, path: Path, store=None) -> int:
    """docs/results.md from a results bundle (a study's, `ablate-decide`), the store adding the panel overlays
    where it still has the runs' artifacts."""
    if not bundle.finished():
        print(f"ablate-report: error: the bundle {folder} has no finished runs", file=sys.stderr)
        return 2
    study = bundle.study
    what = (f"the study `ablate-decide {' '.join(study['overrides'])} max_seeds={study.get('max_seeds')} "
            f"seeds_per_round={study.get('seeds_per_round', 3)}`"
            if study.get("overrides") else "a results bundle")
    source = f"`ablate-report --bundle {folder} --results {path}` from {what}, its bundle committed in `{folder}/`"
    return _results(bundle, path, source, store, keep=folder)


def _results(bundle, path: Path, source: str, store, keep: Path | None = None) -> int:
    """The results document: the claims first (families, verdicts, what the undecided need), the table, Fig. 6,
    the panels, the runs' commits and configuration hashes. The panels come from the store where it has the runs'
    artifacts; `keep` (a bundle's folder) keeps them beside the bundle, so that a document made from the bundle
    alone, the store gone, still shows them (`_kept_panels`)."""
    import hashlib
    import os
    import shutil
    import tempfile

    from ablate.report.bundle import machines
    from ablate.report.claims import load_config, sesoi_table
    from ablate.report.render import claims_file, render, write_files
    from ablate.report.table import build, slug

    rep = render(build(bundle.runs), bundle)
    figs = path.parent / path.stem  # docs/results.md's figures in docs/results/, another document's beside it
    figs.mkdir(parents=True, exist_ok=True)
    for old in figs.glob("*.png"):
        old.unlink()
    with tempfile.TemporaryDirectory() as tmp:
        write_files(rep, Path(tmp) / "report")
        shutil.copy(rep.paths["png"], figs / "fig6.png")
        chosen: dict[str, str] = {}
        fetched = {v: f / "gallery.png" for v, f in _panels(store, rep, Path(tmp), chosen).items()
                   if (f / "gallery.png").exists()}
        if keep is not None and fetched:
            _keep_panels(keep, fetched, chosen)
        if keep is not None:  # the document shows the bundle's own copies
            galleries = {v: Path(os.path.relpath(png, path.parent)) for v, png in _kept_panels(keep, bundle).items()}
        else:
            galleries = {}
            for v, png in fetched.items():
                shutil.copy(png, figs / f"panel-{slug(v)}.png")
                galleries[v] = Path(path.stem) / f"panel-{slug(v)}.png"
        panels = [f"**{v}**\n\n![panel of {v}]({png.as_posix()})" for v, png in sorted(galleries.items())]
    finished = bundle.finished()
    hashes = sorted({r["config_hash"] for r in finished})
    commits = sorted({r["commit"][:12] + ("-dirty" if r["commit"].endswith("-dirty") else "") for r in finished})
    cpu_h = sum((r["end_ms"] - r["start_ms"]) / 3.6e6 * r["threads"] for r in finished)
    cfg = load_config(claims_file(bundle))
    primary = [c for c in cfg.claims if c.family == "primary"]
    recipe = path.parent / "recipe.md"
    lines = [
        "# Results: the A–F ablation on the procedural world", "",
        f"Generated by {source}. {len(finished)} finished runs of {len({r['config_key'] for r in finished})} "
        f"configurations ({cpu_h:.1f} CPU-hours of training, evaluation and closed loop), computed by "
        f"{'commit' if len(commits) == 1 else 'commits'} {', '.join(f'`{c}`' for c in commits)}; run hash "
        f"`{hashlib.sha256(' '.join(hashes).encode()).hexdigest()[:16]}` (the runs' `ablate.config_hash`, sorted and hashed)."
        + (f" {trained}" if (trained := machines(finished)) else ""),
        "", "## The claims (test split)", "", rep.claims or "No claims: fewer than two configurations.", "",
        "The primary family, each with the sentence of the paper it tests:", "",
        *[f"- {c.claim}: “{c.paper}”" for c in primary], "",
        "The smallest effects of interest (conf/claims/paper.yaml), fixed before the study:", "", sesoi_table(cfg), "",
        "## The table (test split)", "", rep.markdown.split("\n\nclaims of the paper")[0], "",
        "## Fig. 6", "", f"![Fig. 6]({path.stem}/fig6.png)", "",
        "## Panel overlays (the same scenes for every variant)", "",
        *(["White: the 50 % and 90 % attention-mass contours; cyan: the expert's true cause; green: the expert's plan; "
           "red: the model's.", "", *panels] if panels else
          ["Not in this document: the runs' artifacts were not in the store it was generated with."]), "",
        *_attention(rep, path),
        "## The recipe", "",
        "The recipe's own ablation is in [recipe.md](recipe.md)." if recipe.exists() else "No recipe table yet.",
        *(["", "The model and batch shapes, at equal wall time, are in [shapes.md](shapes.md)."]
          if (path.parent / "shapes.md").exists() else []), ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    print(f"written: {path} and {figs}/")
    return 0


ATTENTION = Path("results") / "attention"  # beside a results document: the bundle of runs that log attention's measures


def _attention(rep, path: Path) -> list[str]:
    """Attention that explains, where this document's runs predate its measures: those of the committed bundle
    docs/results/attention/ (runs at a later commit; the whole of it in attention.md). Runs that log them show
    them in their own table."""
    from ablate.report.bundle import load
    from ablate.report.render import faithfulness_by_kind, stability
    from ablate.report.table import build, explains

    folder = path.parent / ATTENTION
    if explains(rep) or path.stem == "attention" or not (folder / "runs.json").exists():  # its own, in its table
        return []
    b = load(folder)  # its tables alone: no claims, no page
    table, by_kind, seeds = explains(build(b.runs)), faithfulness_by_kind(b), stability(b)
    commits = sorted({r["commit"][:12] for r in b.finished()})
    return ["## Attention that explains (test split)", "",
            f"This document's runs predate these measures. From the bundle `docs/{ATTENTION.as_posix()}/` "
            f"({len(b.finished())} runs, {'commit' if len(commits) == 1 else 'commits'} {', '.join(commits)}; the whole "
            f"document of those runs: [attention.md](attention.md)):", "", table or "No run there logs them.", "",
            *([by_kind, ""] if by_kind else []), *([seeds, ""] if seeds else [])]


PANELS = "panels"  # in a bundle's folder: each variant's panel gallery, panels.json naming the run it came from


def _keep_panels(folder: Path, galleries: dict[str, Path], chosen: dict[str, str]) -> None:
    """The galleries just fetched from the store, kept in the bundle's folder (each file written whole)."""
    import os
    import shutil

    from ablate.report.table import slug

    out = folder / PANELS
    out.mkdir(parents=True, exist_ok=True)
    index = out / "panels.json"
    manifest = json.loads(index.read_text()) if index.exists() else {}
    for v, png in galleries.items():
        tmp = out / f".{slug(v)}.png.tmp"
        shutil.copy(png, tmp)
        os.replace(tmp, out / f"{slug(v)}.png")
        manifest[v] = {"run_id": chosen[v], "file": f"{slug(v)}.png"}
    tmp = index.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, index)


def _kept_panels(folder: Path, bundle) -> dict[str, Path]:
    """The galleries a bundle's folder keeps, each only while the run it came from is one of the bundle's finished
    runs of the same label (a panel of a run the bundle no longer holds is left out)."""
    from ablate.report.table import labelled

    index = folder / PANELS / "panels.json"
    if not index.exists():
        return {}
    ours = {(r["label"], r["run_id"]) for r in labelled(bundle.finished())}
    return {v: folder / PANELS / e["file"] for v, e in json.loads(index.read_text()).items()
            if (v, e["run_id"]) in ours and (folder / PANELS / e["file"]).exists()}


def _panels(store, rep, into: Path, chosen: dict[str, str] | None = None) -> dict[str, Path]:
    """Each variant's interpretability folder from the store, where the store has the run."""
    from ablate.report.html import fetch

    if store is None:
        return {}
    try:
        return fetch(store, rep, into, chosen=chosen)
    except Exception as err:  # a run of the bundle that this store does not hold
        print(f"ablate-report: no panel overlays: {err.__class__.__name__}: {str(err)[:200]}", file=sys.stderr)
        return {}


def _wall_minutes(run) -> float:
    return run.wall_min


def write_study(b, path: Path, regenerate: str, group: str = "recipe") -> int:
    """The table of one or more one-change sweeps over `group` (recipe: docs/recipe.md; shape: docs/shapes.md),
    their runs pooled in the bundle `b` (e.g. every lever on A, a few on F); `regenerate`: the `ablate-report`
    command that writes it again."""
    from ablate.report import recipe
    from ablate.report.bundle import machines

    cells = recipe.collect(b, group)
    if not cells:
        print(f"ablate-report: error: sweep(s) {', '.join(b.sweeps) or '(none)'} have no finished runs to tabulate",
              file=sys.stderr)
        return 2
    used = {r.get("parent") for r in b.finished()}
    sweeps = [f"`{_command_of(s['overrides'])}` (parent run `{p}`, git commit `{s['commit']}`)"
              for p, s in b.sweeps.items() if p in used]
    study = recipe.STUDIES[group]
    text = "\n".join([
        study.title, "",
        f"Generated by `{regenerate}` from " + "; ".join(sweeps) + ". " + study.what
        + (f" {trained}" if (trained := machines(b.finished())) else ""), "",
        recipe.table(cells, group), ""])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(text)
    return 0
