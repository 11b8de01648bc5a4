"""`ablate-drive`: drive a policy closed loop over the first test scenes and print the table.

    ablate-drive --policy expert|cv|idm|<run id> [--scenes N] [--horizon S] [--suite nudge,recover,...|all] [overrides ...]
    ablate-drive --parent <sweep run id> [--scenes N] [--suite ...]

A trained run is rebuilt from its logged config and checkpoint, driven, and its closed_loop.* metrics and the
per-scene rows (closed_loop/scenes.csv) are logged to it. The references' world comes from the config and the
overrides given (`data=default`); a run's from its own config.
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
        raise DriveError(f"no run {run_id} in {store.uri}; give a run id from the MLflow UI (or --policy expert|cv)") from None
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
                     cl.strip_every, app.interpret.tile_px, out)
    text = evaluate.table([*refs, mine])
    if cl.suites:
        rates = evaluate.suites([*evaluate.reference_policies(cl.references), policy], world, app.data.test.seed_start, cl)
        for who, m in rates.items():
            metrics.update(m if who == name else {k.replace("closed_loop.", f"closed_loop_ref.{who}.", 1): x
                                                  for k, x in m.items()})
        text += "\n\nstress suites, the share of scenes passed:\n" + evaluate.suite_table(rates, cl.suites)
    per_scene = {f"closed_loop_{m}": np.array([r[m] for r in mine.rows], np.float32) for m in METRICS}
    per_scene["closed_loop_kind"] = np.array([KINDS.index(k) for k in sc.kinds], np.int64)  # for `where: <kind>`
    per_scene["closed_loop_scene"] = np.array(sc.seeds, np.int64)  # the world seed of each drive: the pairing key
    return text, metrics, csv.parent, per_scene


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="ablate-drive", description=__doc__.split("\n\n")[0])
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--policy", help="expert, cv, idm, or a trained run's id")
    who.add_argument("--parent", help="a sweep's parent run id: drive each of its FINISHED children")
    p.add_argument("--scenes", type=int, default=None, help="test scenes to drive (default: closed_loop.scenes)")
    p.add_argument("--horizon", type=float, default=None, help="seconds per scene (default: closed_loop.horizon_s)")
    p.add_argument("--suite", default=None, help="also drive stress suites: nudge,recover,slow_car,stop_sign,red_light "
                   "(comma-separated) or all (default: closed_loop.suites)")
    p.add_argument("--out", default=None, help="where scenes.csv goes (default: <tracking.root>/drive/<policy>)")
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
    from ablate.tracking import RunTracker, TrackingError, get_run, open_store, sweep_children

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
    if a.parent:
        kids = [r for r in sweep_children(store, a.parent, finished_only=True) if "ablate.reused_run" not in r.tags]
        if not kids:
            raise DriveError(f"sweep {a.parent} has no FINISHED trained child in {store.uri}; check the id "
                             "(the parent's run id, shown as the sweep's run in the MLflow UI)")
        ids = [r.run_id for r in sorted(kids, key=lambda r: r.name)]
    else:
        ids = [a.policy]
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


if __name__ == "__main__":
    main()
