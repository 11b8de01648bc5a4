"""`ablate-drive`: drive a policy closed loop over the first test scenes and print the table.

    ablate-drive --policy expert|cv|idm|tracked|<run id> [--scenes N] [--horizon S] [--suite nudge,recover,...|all] [overrides ...]
    ablate-drive --parent <sweep run id> [--scenes N] [--suite ...]
    ablate-drive --parent <sweep id>[,<sweep id>...] [--label A ...] --split val --track-step 1,2,3,4 [--doc docs/controller.md]

A trained run is rebuilt from its logged config and checkpoint, driven, and its closed_loop.* metrics and the
per-scene rows (closed_loop/scenes.csv) are logged to it. The references' world comes from the config and the
overrides given (`data=default`); a run's from its own config. `--split val` drives the validation scenes instead,
the split a driving setting is chosen on: `--track-step` compares the controller's preview (the plan's waypoint the
ego follows) over the runs, a what-if logged to no run, its table printed and, with `--doc`, written.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

log = logging.getLogger("ablate.drive")


class DriveError(Exception):
    """A one-line reason the drive cannot start."""


def load_run(store, run_id: str):
    """(its AppConfig, its model with the trained weights) from a run's logged config.yaml and checkpoint."""
    from omegaconf import DictConfig, OmegaConf

    from ablate.checkpoint import load_checkpoint
    from ablate.config import ConfigError, to_object
    from ablate.models import build_model
    from ablate.tracking import TrackingError, fetch_artifact, get_run

    try:
        r = get_run(store, run_id)
    except TrackingError:
        raise DriveError(f"no run {run_id} in {store.uri}; give a run id from the MLflow UI (or --policy expert|cv|idm|tracked)") from None
    if r.tags.get("ablate.role") == "sweep":
        raise DriveError(f"run {run_id} is a sweep's parent; drive its children with --parent {run_id}")
    with tempfile.TemporaryDirectory() as tmp:
        cfg_path = fetch_artifact(store, run_id, "config.yaml", Path(tmp))
        ckpt = fetch_artifact(store, run_id, "checkpoint/model.pt", Path(tmp))
        if cfg_path is None or ckpt is None:
            raise DriveError(f"run {run_id} has no config.yaml or checkpoint/model.pt (status {r.status}); "
                             "only a run that finished training can drive")
        raw = OmegaConf.load(cfg_path)
        if not isinstance(raw, DictConfig):
            raise DriveError(f"run {run_id}'s config.yaml is not a mapping; it was not written by ablate-train")
        try:
            app = to_object(raw)
        except ConfigError as err:
            raise DriveError(f"run {run_id}'s logged config does not load: {err}") from None
        model = build_model(app.model, app.raster, app.world, app.seed)
        try:
            load_checkpoint(model, Path(ckpt))
        except RuntimeError as err:
            first = next((ln.strip() for ln in str(err).splitlines()[1:] if ln.strip()), str(err))
            raise DriveError(f"run {run_id}'s checkpoint does not fit the model its config builds ({first[:300]}); "
                             "was it trained by another version of ablate?") from None
    return app, model


def test_scenes(app, world, cl):
    """The test scenes a closed loop drives, with the expert's drives of them, and the closed-loop config they allow:
    the world's first seeds, or a log's first scenarios by log replay, where what needs the world (counterfactual
    drives, the drive strips of the panel, the stress suites) is left out."""
    from ablate.drive import evaluate

    if app.data.source == "world":
        return evaluate.scenes(world, app.data.test.seed_start, cl), cl
    from ablate.womd.cache import scenes as logged

    sc = evaluate.log_scenes(world, logged(world, app.data, "test", cl.scenes, cl.horizon_s), cl)
    return sc, dataclasses.replace(cl, counterfactuals=0, strips=False, suites=[])


def drive_run(name: str, app, model, cl, out: Path):
    """Drive one trained model in its own test world, with the references.
    -> (table, metrics, the folder written (scenes.csv, attention.csv), per-scene arrays closed_loop_<metric> for
    the claims' paired tests)"""
    from ablate.data.cache import split_world
    from ablate.data.config import SAMPLE_KINDS as KINDS
    from ablate.drive import evaluate
    from ablate.drive.causes import AttentionOverDrive
    from ablate.drive.rollout import ModelPolicy
    from ablate.drive.rules import METRICS

    world = split_world(app.world, app.data, "test")
    logs = app.data.source != "world"
    sc, cl = test_scenes(app, world, cl)
    refs = evaluate.references(world, sc, cl)
    policy = ModelPolicy(name, model.cpu(), app.raster, channels_last=app.trainer.channels_last)
    hook = AttentionOverDrive(app.raster, model.grid.stride) if app.model.attention != "none" and not logs else None
    mine = evaluate.drive(policy, world, sc, cl, on_step=hook)
    metrics = evaluate.run_metrics(mine, refs, policy)
    csv = evaluate.write_rows(out / "scenes.csv", sc, [*refs, mine])
    if hook is not None:
        metrics.update(hook.metrics())
        evaluate.write_csv(out / "attention.csv", hook.steps)
    if cl.counterfactuals:
        metrics.update(evaluate.counterfactuals(policy, world, sc, mine, cl, hook, app.raster, model.grid.stride))
    if hook is not None and cl.strips:  # the panel seeds lie outside every split (AppConfig checks it)
        from ablate.drive.pictures import drive_strips

        drive_strips(policy, world, app.raster, model.grid.stride, app.interpret.panel_seed, cl.horizon_s,
                     cl.strip_every, app.interpret.tile_px, out, cl.track_step)
    text = evaluate.table([*refs, mine])
    if cl.suites:
        rates = evaluate.suites([*evaluate.reference_policies(cl.references), policy], world, app.data.test.seed_start, cl)
        for who, m in rates.items():
            metrics.update(m if who == name else {k.replace("closed_loop.", f"closed_loop_ref.{who}.", 1): x
                                                  for k, x in m.items() if ".fail." not in k})  # theirs: printed
        text += "\n\nstress suites, the share of scenes passed:\n" + evaluate.suite_table(rates, cl.suites)
    per_scene = {f"closed_loop_{m}": np.array([r[m] for r in mine.rows], np.float32) for m in METRICS}
    per_scene["closed_loop_kind"] = np.array([KINDS.index(k) for k in sc.kinds], np.int64)  # for `where: <kind>`
    per_scene["closed_loop_scene"] = np.array(sc.seeds, np.int64)  # the world seed of each drive: the pairing key
    return text, metrics, csv.parent, per_scene


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="ablate-drive", description=__doc__.split("\n\n")[0])
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--policy", help="expert, cv, idm, tracked (the expert's own plans "
                     "through the tracker), or a trained run's id")
    who.add_argument("--parent", help="a sweep's parent run id: drive each of its FINISHED children")
    p.add_argument("--scenes", type=int, default=None, help="test scenes to drive (default: closed_loop.scenes)")
    p.add_argument("--horizon", type=float, default=None, help="seconds per scene (default: closed_loop.horizon_s)")
    p.add_argument("--suite", default=None, help="also drive stress suites: nudge,recover,slow_car,stop_sign,red_light "
                   "(comma-separated) or all (default: closed_loop.suites)")
    p.add_argument("--out", default=None, help="where scenes.csv goes (default: <tracking.root>/drive/<policy>)")
    p.add_argument("--label", action="append", default=None, help="with --parent: only the children of this row "
                   "(`A`, `A · recipe=dagger`); repeat it for several")
    p.add_argument("--split", choices=("test", "val"), default="test", help="the scenes driven (val: a what-if over "
                   "trained runs, logged to none of them; a setting is chosen there, never on test)")
    p.add_argument("--track-step", default=None, help="with --split val: the controller previews to compare, "
                   "comma-separated (closed_loop.track_step values, e.g. 1,2,3,4)")
    p.add_argument("--doc", default=None, help="with --split val: also write the table to this markdown file")
    p.add_argument("overrides", nargs="*", help="config overrides (tracking.root=..., data=default, closed_loop.batch=...)")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    t0 = time.perf_counter()
    try:
        text, where = _main(a)
        print(text)
        print(f"ablate-drive: done in {time.perf_counter() - t0:.0f} s; {where}")
    except DriveError as err:
        print(f"ablate-drive: {err}", file=sys.stderr)
        sys.exit(2)


def _main(a) -> tuple[str, str]:
    """(the tables, where the results went)."""
    from ablate.config import ConfigError, load
    from ablate.drive import evaluate
    from ablate.drive.config import POLICIES, ClosedLoopConfig
    from ablate.tracking import RunTracker, TrackingError, get_run, open_store

    try:
        app = load(a.overrides)
        cl = dataclasses.asdict(app.closed_loop)
        cl.update({k: v for k, v in (("scenes", a.scenes), ("horizon_s", a.horizon)) if v is not None})
        if a.suite:
            from ablate.drive.suites import SUITES

            cl["suites"] = list(SUITES) if a.suite == "all" else a.suite.split(",")
        cfg = ClosedLoopConfig(**cl)
    except (ConfigError, ValueError) as err:
        raise DriveError(str(err)) from None
    root = Path(app.tracking.root)
    if (a.track_step or a.doc) and a.split != "val":
        raise DriveError("--track-step and --doc compare settings, which is done on validation: add --split val")
    if a.split == "val":
        if a.policy in POLICIES:
            raise DriveError(f"--split val compares trained runs; give --parent or a run id, not {a.policy!r}")
        return _validation(a, app, cfg)
    if a.policy in POLICIES:
        if cfg.scenes > app.data.test.n:
            raise DriveError(f"--scenes {cfg.scenes} exceeds the test split's {app.data.test.n} scenes; give at most "
                             f"{app.data.test.n} or a larger split (data=default)")
        from ablate.data.cache import split_world

        log.info("ablate-drive: driving %s (and the expert) on %d test scenes for %.0f s each", a.policy, cfg.scenes,
                 cfg.horizon_s)
        world = split_world(app.world, app.data, "test")
        sc, cfg = test_scenes(app, world, cfg)
        refs = evaluate.references(world, sc, dataclasses.replace(cfg, references=list(dict.fromkeys(["expert", a.policy]))))
        out = evaluate.write_rows(Path(a.out or root / "drive" / a.policy) / "scenes.csv", sc, refs)
        text = evaluate.table(refs)
        if cfg.suites:
            names = list(dict.fromkeys(["expert", a.policy]))
            rates = evaluate.suites(evaluate.reference_policies(names), world, app.data.test.seed_start, cfg)
            text += "\n\nstress suites, the share of scenes passed:\n" + evaluate.suite_table(rates, cfg.suites)
        return text, f"per scene: {out}"
    try:
        store = open_store(app.tracking)
    except TrackingError as err:
        raise DriveError(str(err)) from None
    ids = _runs(a, store)
    tables = []
    for i, run_id in enumerate(ids, 1):
        app_r, model = load_run(store, run_id)
        if cfg.scenes > app_r.data.test.n:
            raise DriveError(f"--scenes {cfg.scenes} exceeds run {run_id}'s test split ({app_r.data.test.n} scenes); "
                             f"give at most {app_r.data.test.n}")
        run = get_run(store, run_id)
        log.info("ablate-drive: run %d of %d, %s (%s): %d test scenes for %.0f s each, with the expert and constant "
                 "velocity", i, len(ids), run_id, run.name, cfg.scenes, cfg.horizon_s)
        text, metrics, csv, _ = drive_run(run.tags.get("ablate.variant", "model"), app_r, model, cfg,
                                       Path(a.out or root / "drive" / run_id))
        tracker = RunTracker(store, run_id, flush_every=1000)
        tracker.log_metrics(metrics, app_r.trainer.steps)
        tracker.flush()
        tracker.log_artifacts(csv, "closed_loop")
        tables.append(f"run {run_id} ({run.name}):\n{text}")
    return "\n\n".join(tables), (f"closed_loop.* metrics and closed_loop/ logged to {', '.join(ids)}; `make ui` "
                                  "shows them (http://127.0.0.1:5000)")


def _runs(a, store) -> list[str]:
    """The run ids --policy/--parent name: the sweeps' FINISHED trained children (those of the --label rows, where
    given), by name, or the one run."""
    from ablate.tracking import sweep_children

    if not a.parent:
        return [a.policy]
    kids = []
    for parent in a.parent.split(","):
        mine = [r for r in sweep_children(store, parent, finished_only=True) if "ablate.reused_run" not in r.tags]
        if not mine:
            raise DriveError(f"sweep {parent} has no FINISHED trained child in {store.uri}; check the id "
                             "(the parent's run id, shown as the sweep's run in the MLflow UI)")
        kids += mine
    if a.label:
        rows = sorted({r.tags.get("ablate.label", "") for r in kids})
        missing = [x for x in a.label if x not in rows]
        if missing:
            raise DriveError(f"the sweep(s) {a.parent} have no row {missing[0]!r}; their rows: {', '.join(rows)}")
        kids = [r for r in kids if r.tags.get("ablate.label", "") in a.label]
    return [r.run_id for r in sorted(kids, key=lambda r: r.name)]


VAL_COLUMNS = ("score", "collision_at_fault", "speeding", "offroad", "stuck", "progress", "jerk_max")


def _validation(a, app, cfg) -> tuple[str, str]:
    """Each run driven on its first validation scenes once per controller preview, logged to no run: per row
    (a configuration) and preview, the metrics' mean ± SD over its seeds."""
    from ablate.data.cache import split_world
    from ablate.drive import evaluate
    from ablate.drive.evaluate import Validation
    from ablate.drive.rollout import ModelPolicy
    from ablate.tracking import TrackingError, get_run, open_store

    suites = cfg.suites if a.suite else []  # on validation only when asked for (the configured ones are the test's)
    why: dict[tuple[str, int], list[dict[str, float]]] = {}  # (row, preview) -> per seed: the suites' reasons of failure

    try:
        steps = sorted({int(k) for k in (a.track_step or str(cfg.track_step)).split(",")})
    except ValueError:
        raise DriveError(f"--track-step {a.track_step!r}: give whole numbers of steps, comma-separated (1,2,3)") from None
    if steps[0] < 1:
        raise DriveError(f"--track-step {a.track_step!r}: a preview is at least 1 step")
    try:
        store = open_store(app.tracking)
    except TrackingError as err:
        raise DriveError(str(err)) from None
    ids = _runs(a, store)
    got: dict[str, dict[int, list[dict[str, float]]]] = {}  # row -> preview -> per seed
    seeds: dict[str, list[int]] = {}
    n_scenes = 0
    for i, run_id in enumerate(ids, 1):
        app_r, model = load_run(store, run_id)
        n_scenes = a.scenes or app_r.closed_loop.val_scenes or cfg.scenes
        if n_scenes > app_r.data.val.n:
            raise DriveError(f"--scenes {n_scenes} exceeds run {run_id}'s validation split ({app_r.data.val.n} scenes)")
        tags = get_run(store, run_id).tags
        row = tags.get("ablate.label") or tags.get("ablate.variant", "run")
        seeds.setdefault(row, []).append(app_r.seed)
        world = split_world(app_r.world, app_r.data, "val")
        for k in steps:
            drive_cfg = dataclasses.replace(cfg, val_scenes=n_scenes, track_step=k, **({"horizon_s": a.horizon} if a.horizon else {}))
            log.info("ablate-drive: run %d of %d, %s (%s seed %d): %d validation scenes, track_step %d", i, len(ids),
                     run_id, row, app_r.seed, n_scenes, k)
            m = Validation(world, app_r.data.val.seed_start, drive_cfg, app_r.raster, app_r.trainer.channels_last)(model)
            cells = {c: m[f"val.closed_loop.{c}"] for c in VAL_COLUMNS}
            if suites:  # built from the validation seeds: the test split's stay undriven
                policy = ModelPolicy(row, model, app_r.raster, app_r.trainer.channels_last)
                rates = evaluate.suites([policy], world, app_r.data.val.seed_start,
                                        dataclasses.replace(drive_cfg, suites=suites))[row]
                cells.update({f"suite {n}": rates[f"closed_loop.suite.{n}.pass"] for n in suites})
                why.setdefault((row, k), []).append({key: x for key, x in rates.items() if ".fail." in key})
            got.setdefault(row, {}).setdefault(k, []).append(cells)
    text = val_table(got, seeds, a.horizon or cfg.horizon_s, n_scenes)
    if suites:
        from ablate.drive.suites import why_cell

        text += (f"\n\nsuite <name>: the share of the stress suite's {cfg.suite_scenes} scenes passed (ablate/drive/suites.py), "
                 "the suite's scenes built from the validation seeds. Why the drives failed, the share of scenes by "
                 "each reason, mean over the row's seeds (a drive can fail by several):\n\n"
                 f"| row | track_step | {' | '.join(suites)} |\n|---|---|" + "---|" * len(suites))
        for (row, k), ms in why.items():
            mean = {key: float(np.mean([m[key] for m in ms])) for key in ms[0]}
            text += f"\n| {row} | {k} | " + " | ".join(why_cell(n, mean.get) for n in suites) + " |"
    if a.doc:
        quote = lambda x: f"'{x}'" if " " in x else x  # noqa: E731
        cmd = " ".join(["ablate-drive", *(["--parent", a.parent] if a.parent else ["--policy", a.policy]),
                        *[f"--label {quote(x)}" for x in a.label or []], "--split val",
                        *([f"--suite {a.suite}"] if a.suite else []),
                        f"--track-step {','.join(map(str, steps))}", *([f"--scenes {a.scenes}"] if a.scenes else []),
                        f"--doc {a.doc}", *a.overrides])
        Path(a.doc).parent.mkdir(parents=True, exist_ok=True)
        Path(a.doc).write_text(f"# The controller's preview, on validation\n\nGenerated by `{cmd}`.\n\n"
                               "In closed loop the ego follows the plan's waypoint `closed_loop.track_step` steps ahead "
                               "(ablate/drive/rollout.py `Track`): the acceleration that reaches its distance along the "
                               "plan in that time, pure pursuit for the curvature. A short preview follows the plan "
                               "closely and amplifies its errors (the acceleration's gain goes as 1/t²); a long one "
                               "smooths them and lags. Chosen here, on validation scenes, never on the test scenes.\n\n"
                               f"{text}\n")
    return text, f"logged to no run (a what-if on validation){'; written: ' + a.doc if a.doc else ''}"


def val_table(got: dict[str, dict[int, list[dict[str, float]]]], seeds: dict[str, list[int]], horizon_s: float,
              scenes: int) -> str:
    """The preview table: per row and track_step, the closed-loop metrics' mean ± SD over the row's seeds; bold:
    each row's best mean score."""
    extra = list(dict.fromkeys(c for by_step in got.values() for rows in by_step.values() for r in rows for c in r
                               if c not in VAL_COLUMNS))  # the suites' pass rates, where driven
    head = ["row", "seeds", "track_step", *VAL_COLUMNS, *extra]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row, by_step in got.items():
        best = max(by_step, key=lambda k: np.mean([r["score"] for r in by_step[k]]))
        for k, rows in sorted(by_step.items()):
            cells = []
            for c in (*VAL_COLUMNS, *extra):
                x = np.array([r[c] for r in rows])
                cell = f"{x.mean():.3f}" + (f" ± {x.std(ddof=1):.3f}" if len(x) > 1 else "")
                cells.append(f"**{cell}**" if c == "score" and k == best else cell)
            lines.append(f"| {row} | {','.join(map(str, seeds[row]))} | {k} | " + " | ".join(cells) + " |")
    return ("\n".join(lines) + f"\n\neach run driven on its first {scenes} validation scenes for {horizon_s:g} s per "
            "preview; mean ± SD over the row's seeds; rates over scenes (the rules of ablate/drive/rules.py); bold: the "
            "row's best mean score.")


if __name__ == "__main__":
    main()
