"""`ablate-report`: a sweep's comparison table (and its claims), again; or a results document or the recipe's table
from a sweep (`ablate.report.docs`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ablate.report.docs import write_results, write_results_bundle
from ablate.report.render import render, write_files, write_report


def main(argv: list[str] | None = None) -> int:
    from ablate.tracking import TrackingConfig, TrackingError, get_run, latest_sweep, open_store

    ap = argparse.ArgumentParser(prog="ablate-report", description="The comparison table of a sweep.")
    ap.add_argument("--parent", action="append", help="the sweep's parent run id (default: the latest sweep); "
                    "--recipe, --shapes and --export-bundle take several")
    ap.add_argument("--experiment", default="ablate")
    ap.add_argument("--root", default="runs", help="tracking.root of the sweep")
    ap.add_argument("--uri", default=None, help="tracking.uri, when the sweep logged to a server")
    ap.add_argument("--claims", action="store_true", help="print only the claims table (the paper's findings as "
                    "verdicts, conf/claims/paper.yaml); every report with two or more variants has it")
    ap.add_argument("--results", metavar="PATH", help="write the results document of a sweep (docs/results.md: the "
                    "table, Fig. 6, claims, per-kind lift, panels, commit) to PATH, its figures beside it")
    ap.add_argument("--recipe", metavar="PATH", help="write the recipe's ablation table of a recipe sweep "
                    "(`ablate-train -m experiment=recipe`) to PATH, Markdown, with the command and commit; with "
                    "--bundle FOLDER (docs/results/recipe), the --parent sweeps join that bundle first and the table "
                    "is the bundle's, so it outlives the store")
    ap.add_argument("--shapes", metavar="PATH", help="write the table of a shapes sweep (`ablate-train -m "
                    "experiment=shapes`: model and batch shapes at equal wall time) to PATH, Markdown, likewise")
    ap.add_argument("--bundle", metavar="FOLDER", action="append", help="report from a results bundle "
                    "(docs/results/study: a study's runs, per-sample metrics and looks) instead of a sweep in the store; "
                    "with --results, the store adds the panel overlays where it still has the runs; --variance takes "
                    "several; with --recipe or --shapes, the bundle of that table (created by its first --parent)")
    ap.add_argument("--any-code", action="store_true", help="pair runs computed by different versions of the code "
                    "(ablate.code_digest) in the claims; by default they are refused")
    ap.add_argument("--variance", metavar="PATH", help="write the variance-reduction study's table (`ablate-decide "
                    "... claims=conf/claims/variance.yaml`) from --bundle to PATH")
    ap.add_argument("--export-bundle", metavar="FOLDER", help="write the sweep's results bundle (every run's identity, "
                    "times, metrics and per-sample test metrics: a few MB to commit) to FOLDER")
    ap.add_argument("--columns", metavar="LIST", help="the Markdown's and the LaTeX's columns, comma-separated metric "
                    "keys (`ade,fde,collision_m2,entropy_norm`; `test.` optional), or `all`; default: the compact set "
                    "(ablate.report.table.COMPACT); the CSV keeps every column")
    ap.add_argument("--html", action="store_true", help="also write the sweep's page (index.html: tables, galleries, "
                    "counterfactuals, failure cases); a sweep writes it when it ends")
    args = ap.parse_args(argv)
    group = "recipe" if args.recipe else "shape" if args.shapes else None
    if args.bundle and group is None:
        return _from_bundle(args)
    if args.bundle and group is not None and not args.parent:  # the table again from what is committed: no store
        return _study(args, group, None, [])
    try:
        store = open_store(TrackingConfig(uri=args.uri, root=args.root, experiment=args.experiment))
        parents = args.parent or []
        for p in parents:  # before anything is written: a training run's id is no sweep, and gets nothing logged
            role = get_run(store, p).tags.get("ablate.role")
            if role != "sweep":
                raise TrackingError(f"run {p} is not a sweep's parent run ({'a training run' if role is None else role}); "
                                    "give the parent's id (the sweep's row in the MLflow UI), or leave --parent out "
                                    "for the latest sweep")
        parent = parents[0] if parents else None
        if parent is None:
            parent = latest_sweep(store)
            if parent is None:
                raise TrackingError(f"no sweep in experiment {args.experiment!r}; run `ablate-train -m ...` first")
        if group is not None:
            return _study(args, group, store, parents or [parent])
        if args.results:
            return write_results(store, parent, Path(args.results), Path(args.root) / "reports", args.root)
        if args.export_bundle:
            from ablate.report.bundle import export, save

            b = export(store, parents or [parent])
            save(b, Path(args.export_bundle))
            print(f"written: {args.export_bundle}/ ({len(b.runs)} runs of sweep {', '.join(parents or [parent])})")
            return 0
        rep = write_report(store, parent, Path(args.root) / "reports", html=args.html, names=args.columns)
    except (TrackingError, ValueError) as err:
        print(f"ablate-report: error: {err}", file=sys.stderr)
        return 2
    if args.claims:
        print(rep.claims or "no claims: the sweep needs two or more variants with per-sample test metrics")
        return 0 if rep.claims else 1
    print(rep.markdown)
    print(f"\nwritten: {', '.join(str(p) for p in rep.paths.values() if p.exists())}")
    return 0


def _study(args, group: str, store, parents: list[str]) -> int:
    """docs/recipe.md or docs/shapes.md: from the sweeps `parents` in the store, or from a bundle (--bundle FOLDER)
    that those sweeps' runs join first and that is saved with them, so that the table outlives the store and
    grows by sweeps across machines."""
    from ablate.report.bundle import Bundle, export, load, save
    from ablate.report.docs import _report_command, write_study
    from ablate.report.table import label_of
    from ablate.tracking import TrackingError

    path = Path(args.recipe or args.shapes)
    flag = f"{'--recipe' if group == 'recipe' else '--shapes'} {path}"
    try:
        folder = Path(args.bundle[0]) if args.bundle else None
        b = load(folder) if folder is not None and ((folder / "runs.json").exists() or not parents) else Bundle()
        if parents:
            new = export(store, parents, samples=False)
            for r, old in b.held(new.runs):
                print(f"ablate-report: run {r['run_id']} ({label_of(r)}, seed {r['seed']}, commit {r['commit'][:7]}) "
                      f"stays out of {folder}: it holds run {old['run_id']} of the same configuration "
                      f"(commit {old['commit'][:7]}), one run per configuration; for both, give this sweep a bundle "
                      "of its own (--bundle NEW_FOLDER)", file=sys.stderr)
            joined = b.add(new.runs, {})
            b.sweeps.update({p: new.sweeps[p] for p in parents})
            if folder is not None:
                save(b, folder)
                print(f"{folder}/: {joined} run(s) of sweep(s) {', '.join(parents)} joined, {len(b.runs)} in all")
    except (TrackingError, ValueError, FileNotFoundError) as err:
        print(f"ablate-report: error: {err}", file=sys.stderr)
        return 2
    regenerate = f"ablate-report {flag} --bundle {folder}" if folder is not None else \
        f"{_report_command(args.root)} {flag}{''.join(' --parent ' + p for p in parents)}"
    return write_study(b, path, regenerate, group)


def _from_bundle(args) -> int:
    from ablate.report.bundle import load
    from ablate.report.table import build
    from ablate.tracking import TrackingConfig, TrackingError, open_store

    try:
        b = load(Path(args.bundle[0]))
        for more in args.bundle[1:]:
            other = load(Path(more))
            b.add(other.runs, other.samples)
        if args.variance:
            return _variance(b, args)
        if args.results:
            store = None
            try:
                if not (args.uri or (Path(args.root) / "mlflow.db").exists()):  # opening one would create it empty
                    raise TrackingError(f"none under {args.root}; --root or --uri names the study's")
                store = open_store(TrackingConfig(uri=args.uri, root=args.root, experiment=args.experiment))
            except TrackingError as err:
                print(f"ablate-report: no store for the panels ({err})", file=sys.stderr)
            return write_results_bundle(b, Path(args.bundle[0]), Path(args.results), store)
        rep = render(build(b.runs), b, args.any_code, args.columns)
    except (ValueError, FileNotFoundError) as err:
        print(f"ablate-report: error: {err}", file=sys.stderr)
        return 2
    if args.claims:
        print(rep.claims or "no claims: the bundle needs two or more configurations with per-sample test metrics")
        return 0 if rep.claims else 1
    write_files(rep, Path(args.root) / "reports" / Path(args.bundle[0]).name)
    print(rep.markdown)
    print(f"\nwritten: {', '.join(str(p) for p in rep.paths.values() if p.exists())}")
    return 0


def _variance(b, args) -> int:
    from ablate.report import variance
    from ablate.report.claims import load_config
    from ablate.report.render import CLAIMS, claims_file

    path = claims_file(b) if b.study.get("claims") else CLAIMS.parent / "variance.yaml"
    claims = path.relative_to(CLAIMS.parents[2]) if path.is_relative_to(CLAIMS.parents[2]) else path
    commits = sorted({r["commit"][:12] for r in b.finished()})
    table = variance.table(b, load_config(path))
    text = "\n".join([
        "# Fewer seeds for the same answer: variance reduction, measured", "",
        f"Generated by `ablate-report --variance {args.variance}{''.join(' --bundle ' + x for x in args.bundle)}` from "
        f"the study `ablate-decide {' '.join(b.study.get('overrides', ['experiment=ablation']))} claims={claims} "
        f"bundle={args.bundle[0]} max_seeds={b.study.get('max_seeds', 6)} seeds_per_round={b.study.get('seeds_per_round', 6)}` "
        f"({len(b.finished())} finished runs; commits {', '.join(commits)}). "
        + (variance.__doc__ or "").split("\n\n")[1].replace("\n", " "), "",
        table, "",
        *(["Rows with fewer than 2 seeds are still to be trained: the same `ablate-decide` command continues the "
           "study from its committed bundle, and this command then rewrites the table.", ""]
          if any(ln.split(" | ")[3] == "–" for ln in table.splitlines()[2:]) else [])])
    Path(args.variance).parent.mkdir(parents=True, exist_ok=True)
    Path(args.variance).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
