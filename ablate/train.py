"""`ablate-train`: the Hydra app. One job = build the data, build the model, fit, log to MLflow.

    ablate-train variant=F seed=1                              # one run
    ablate-train -m variant=A,B,C,D,E,F seed=0,1,2             # a sweep: one parent run, one child per job
    ablate-train -m variant=B model/attention=atrous,local     # any component is one override away
    ablate-train experiment=ablation                           # A-F x 3 seeds at the CPU default (conf/experiment/)
    ablate-train -m variant=A,B hydra/launcher=local trainer.threads=1   # cores // threads jobs at once
    ablate-train variant=F trainer=smoke data=smoke raster=smoke model/feature_net=debug   # smoke size
    ablate-decide experiment=ablation max_seeds=12 budget_min=150   # seeds in rounds until the claims are decided

Config groups: variant, model/attention, model/bottleneck, model/posenc, model/perception, model/feature_net,
world, raster, data, loss, optim, trainer, tracking, experiment, recipe, shape, hydra/launcher (docs/sweeps.md).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

import ablate.sweep.launchers  # the ablate_jobs resolver of hydra/launcher=local, its warnings filter, the job count
from ablate import tracking
from ablate.config import CONF_DIR, ConfigError, container, load, run_label, to_object
from ablate.identity import PARENT_ENV, SWEPT_ENV, code_digest, config_hash, config_key, flatten, git_commit, machine
from ablate.preflight import expand, preflight
from ablate.report.samples import MAPS_KEPT, SAMPLES_FILE, write_samples
from ablate.sweep.callbacks import JOB_STATUS
from ablate.sweep.plan import Plan, Refuse, Resume, Reuse, Skip, Train, plan_job

log = logging.getLogger("ablate.train")
# the code this process runs, as it was when it started: a launcher's worker runs job after job, and a checkout
# that changes meanwhile does not change what the worker has loaded
CODE = code_digest()  # the computing code (ablate.identity.COMPUTING)
COMMIT = git_commit()
COMPONENTS = ("variant", "model/attention", "model/bottleneck", "model/posenc", "model/perception", "model/feature_net",
              "raster", "world", "data", "trainer", "loss", "optim", "experiment", "recipe", "shape")


def run_job(cfg: DictConfig) -> dict[str, float] | None:
    """Train one configuration; None when skipped (a FINISHED run with the same config exists)."""
    started = time.perf_counter()
    ablate.sweep.launchers.JOBS_IN_PROCESS[0] += 1
    with sigterm_interrupts():  # in a launcher's worker process too
        return _run_job(cfg, started)


def _run_job(cfg: DictConfig, started: float) -> dict[str, float] | None:

    app = to_object(cfg)
    hc = HydraConfig.get()
    choices = {k: str(v) for k, v in hc.runtime.choices.items() if k in COMPONENTS}
    resolved = container(cfg)
    chash = config_hash(resolved)
    out_dir, rank = Path(hc.runtime.output_dir), 0
    if app.trainer.world_size > 1:
        from ablate.distributed import init_distributed, share

        rank = init_distributed(app.trainer, hc.mode == RunMode.MULTIRUN)
        out_dir = Path(share(str(out_dir)))  # every rank uses rank 0's folder: one snapshot, one run id
    store = tracking.open_store(app.tracking) if rank == 0 else None  # only rank 0 talks to MLflow and writes files
    parent = _parent(hc) if hc.mode == RunMode.MULTIRUN else None
    varying = None
    if hc.mode == RunMode.MULTIRUN:  # what the sweep varies: its command line's sweeps and its experiment's params
        varying = set(filter(None, os.environ.get(SWEPT_ENV, "").split(","))) | set(hc.sweeper.get("params") or {})
    label, short = run_label(list(hc.overrides.task), varying)  # "B · attention=atrous": a row, a claim's side
    tags = {"ablate.variant": choices.get("variant", "custom"), "ablate.label": label, "ablate.seed": str(app.seed),
            "ablate.config_hash": chash, "ablate.config_key": config_key(resolved),
            "ablate.git_commit": COMMIT, "ablate.code_digest": CODE, "ablate.data_source": app.data.source,
            **{f"ablate.choice.{k}": v for k, v in choices.items()}}
    name = f"{short}-seed{app.seed}"
    run_file = out_dir / "mlflow_run_id"  # a requeued or restarted job finds its run here and resumes it
    plan: Plan = Train()
    if rank == 0:
        assert store is not None  # rank 0 opened it
        if parent is None:  # a single run: what killed runs left RUNNING ends KILLED first (a sweep does it at start)
            _end_orphans(store, app.tracking.stale_after_s)
        prior_id = run_file.read_text().strip() if run_file.exists() else None
        prior = tracking.prior_run(store, prior_id, app.tracking.stale_after_s) if prior_id else None
        finished = None if app.force else tracking.finished_run(store, chash, CODE)
        plan = plan_job(chash, parent, app.force, prior, finished, CODE, app.resume == "any_code",
                        app.reuse == "any_code")
    if app.trainer.world_size > 1:
        plan = share(plan)
    if rank > 0:
        return None if isinstance(plan, (Skip, Reuse)) else _train(app, out_dir, None, False, started)
    assert store is not None
    if isinstance(plan, Refuse):
        raise ConfigError(plan.why)
    if isinstance(plan, Skip):
        log.info("run %s of this job is FINISHED already", plan.run_id)
        return None
    if isinstance(plan, Reuse):
        log.info("skip %s seed %s: run %s with the same config (hash %s) is FINISHED; force=true retrains",
                 choices.get("variant"), app.seed, plan.run_id, chash)
        if parent:  # this sweep's report still shows the job: a child that points at the run it reuses, with the
            # commit and the code digest that computed it, not this job's
            assert finished is not None
            tracking.reuse_run(store, plan.run_id, name, {**tags, "ablate.reused_run": plan.run_id,
                                                          "ablate.git_commit": finished.commit,
                                                          "ablate.code_digest": finished.code or "unknown",
                                                          "ablate.reused_by_commit": tags["ablate.git_commit"]}, parent)
        return None
    resume = plan.run_id if isinstance(plan, Resume) else None
    if isinstance(plan, Train) and plan.why:
        log.warning("%s: starting a new run", plan.why)
    with tracking.job_run(store, name, tags, parent, app.tracking.flush_every, resume=resume) as run:
        if resume:
            log.info("resuming run %s from %s", resume, out_dir)
            if prior is not None and prior.code != CODE:  # resume=any_code: both versions are on the run
                before = tracking.run_source(store, resume)["tags"]
                run.set_tag("ablate.git_commit", f"{before.get('ablate.git_commit', 'unknown')}+{tags['ablate.git_commit']}")
                run.set_tag("ablate.code_digest", f"{prior.code or 'unknown'}+{CODE}")
        else:
            out_dir.mkdir(parents=True, exist_ok=True)
            run_file.write_text(run.run_id + "\n")
            (out_dir / "snapshot.pt").unlink(missing_ok=True)  # another run's training state is not this one's
            run.log_params(flatten(resolved))
            run.log_text(OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")
        final = _train(app, out_dir, run, hc.mode == RunMode.MULTIRUN, started)
    if hc.mode != RunMode.MULTIRUN:
        print(summary(run.run_id, final, time.perf_counter() - started))
    return final


def summary(run_id: str, final: dict[str, float], seconds: float) -> str:
    """The line a single run ends with: where it is, what it scored, how long it took, where to look."""
    ade, cv, fde = (final.get(k, float("nan")) for k in ("test/ade", "test/cv_ade", "test/fde"))
    return (f"ablate-train: run {run_id} FINISHED in {seconds / 60:.1f} min: test ADE {ade:.3f} m ({ade / cv:.2f} x "
            f"constant velocity), FDE {fde:.3f} m; `make ui` shows it (http://127.0.0.1:5000), "
            f"`ablate-drive --policy {run_id}` drives it")


def _end_orphans(store, stale_after_s: float) -> None:

    for run_id, reason in tracking.end_orphans(store, stale_after_s):
        log.warning("run %s ended KILLED: %s", run_id, reason)


def _parent(hc) -> str | None:
    """The sweep's parent run: from the environment the launcher passed on, else from the sweep folder (workers
    that a running cluster started, such as Ray's, inherit nothing from the process that launched the sweep)."""
    if parent := os.environ.get(PARENT_ENV):
        return parent
    f = Path(hc.sweep.dir) / "parent_run_id"
    return f.read_text().strip() if f.exists() else None


def _train(app, out_dir: Path, run, multirun: bool, started: float) -> dict[str, float]:
    """Data, model, fit (resuming from the job's snapshot if there is one), checkpoint, interpretability."""
    from ablate.data import build_all
    from ablate.data.batches import decision_weights
    from ablate.data.dataset import DrivingDataset
    from ablate.engine import MemoryTracker, fit, seed_everything, torch_device
    from ablate.models import build_model

    # a sweep's launcher built the base config's data already; a job's own processes would nest pools
    paths = build_all(app.world, app.raster, app.data, progress=False, workers=1 if multirun else None)
    ds = {s: DrivingDataset(p, app.data.past_dropout if s == "train" else 0.0, app.seed) for s, p in paths.items()}
    if app.trainer.compile:  # inductor's compiled graphs persist beside the data: once per model shape, not per job
        os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str((Path(app.data.root) / "inductor").absolute()))
    seed_everything(app.seed, app.trainer.threads)
    model = build_model(app.model, app.raster, app.world, app.seed)
    if run is not None and "job.threads" not in tracking.get_run(run.store, run.run_id).params:  # resumed: logged
        import torch

        run.log_params({"model.parameters": sum(p.numel() for p in model.parameters()),
                        "job.threads": torch.get_num_threads()})
    if run is not None:  # process bookkeeping: tags, not params (the compare view plots params)
        for k, v in {"pid": os.getpid(), "host": os.uname().nodename, "machine": machine(str(torch_device(app.trainer))),
                     "in_process": ablate.sweep.launchers.JOBS_IN_PROCESS[0]}.items():
            run.set_tag(f"ablate.job.{k}", str(v))
    if run is not None:
        run.log_datasets({s: (p, _describe(app.data, s, len(ds[s]))) for s, p in paths.items()})
        # the job's fixed cost up to training: planning, the run and its params, the data, the model (a worker's
        # imports come before the job and are not in it; ablate.job.in_process says which of its worker's jobs it is)
        run.log_metrics({"time/setup_s": time.perf_counter() - started}, 0)
    ckpt = out_dir / "model.pt"
    samples: dict = {}  # the test split's per-sample metrics, filled by fit
    maps: dict = {}  # and its attention maps and waypoints, for the interpretability pass
    val_drive = _val_drive(app) if run is not None and app.closed_loop.val_scenes else None
    final = fit(model, ds["train"], ds["val"], ds["test"], replace(app.trainer, seed=app.seed), app.optim, app.loss,
                run if run is not None else MemoryTracker(), app.world.dt_s, ckpt if run is not None else None,
                out_dir / "snapshot.pt", samples, maps, bar=not multirun and sys.stderr.isatty(),
                on_eval=val_drive if val_drive is not None and app.closed_loop.val_every_eval else None,
                recovery=_recovery(app, run) if app.data.recovery.rounds else None,
                draw=decision_weights(ds["train"], app.world.dt_s, app.data.decision_weight))
    if run is None:
        return final
    run.log_artifact(ckpt, "checkpoint")
    at = int(final.get("train/steps", app.trainer.steps))  # the step trained to (fewer where trainer.budget_s ran out)
    if val_drive is not None:
        final.update(_safely(run, "val_closed_loop", "the validation closed loop", lambda: val_drive(model), at))
    if app.interpret.enabled and app.model.attention != "none":
        final.update(_interpret(run, model.cpu(), app, ds["test"], out_dir / "interpret", maps, at, samples))
    if app.closed_loop.enabled:
        final.update(_closed_loop(run, model.cpu(), app, out_dir / "closed_loop", samples, at))
    if maps.get("attention") is not None:  # a few maps, for their stability across seeds (report.render.stability)
        import numpy as np

        samples["attention_map"] = np.asarray(maps["attention"][:MAPS_KEPT], dtype=np.float16)
    write_samples(out_dir / SAMPLES_FILE, samples)
    run.log_artifact(out_dir / SAMPLES_FILE, "samples")  # per-sample test metrics: the claims pair them by scene
    return final


def _describe(data, split: str, n: int) -> str:
    """A split as the run's dataset input says it: its world seeds, or its WOMD shards."""
    sp = getattr(data, split)
    if data.source == "womd":
        return f"WOMD scenarios from {data.womd.shards_of(split)} ({n} samples)"
    return f"world seeds {sp.seed_start}..{sp.seed_start + sp.n - 1} ({n} samples)"


def _recovery(app, run):
    """The run's rounds of expert-labelled recovery data (data.recovery), kept under <data.root>/recovery/<run id>."""
    from ablate.data.cache import split_world
    from ablate.drive.recovery import Recovery

    return Recovery(app.data.recovery, split_world(app.world, app.data, "train"), app.raster, app.data.train.seeds,
                    app.trainer.steps, Path(app.data.root) / "recovery", run.run_id if run is not None else "local",
                    app.seed, app.trainer.channels_last, app.closed_loop.track_step)


def _val_drive(app):
    """The validation split's closed loop (closed_loop.val_scenes scenes): what a recipe is chosen on."""
    from ablate.data.cache import split_world
    from ablate.drive.evaluate import Validation

    logs = None
    if app.data.source != "world":  # a log's validation scenes, driven by log replay (ablate/drive/replay.py)
        from functools import partial

        from ablate.womd.cache import scenes

        logs = partial(scenes, app.world, app.data, "val")  # (n, horizon_s) -> the first n scenes
    return Validation(split_world(app.world, app.data, "val"), app.data.val.seed_start, app.closed_loop, app.raster,
                      app.trainer.channels_last, logs)


def _safely(run, tag: str, what: str, work, at: int) -> dict[str, float]:
    """A pass after the checkpoint and the metrics are safe (interpretability, the closed loops): `work()`'s
    metrics, logged at step `at`. A failure is logged on the run instead (tag ablate.<tag>_error,
    <tag>_traceback.txt), and the run stays FINISHED."""
    import traceback

    t0 = time.perf_counter()
    try:
        metrics = work()
    except Exception as err:
        log.exception("%s failed: %s", what, err)
        run.set_tag(f"ablate.{tag}_error", f"{err.__class__.__name__}: {err}"[:5000])
        run.log_text("".join(traceback.format_exception(err)), f"{tag}_traceback.txt")
        return {}
    log.info("%s: done in %.0f s", what, time.perf_counter() - t0)
    run.log_metrics(metrics, at)
    return metrics


def _closed_loop(run, model, app, out: Path, samples: dict, at: int) -> dict[str, float]:
    """Drive the trained model closed loop on the test scenes (ablate/drive/), with the references. The per-scene
    values join `samples` (closed_loop_<metric>), for the claims' paired tests."""
    from ablate.drive.cli import drive_run

    def work() -> dict[str, float]:
        name = tracking.get_run(run.store, run.run_id).tags.get("ablate.variant", "model")
        text, metrics, csv, per_scene = drive_run(name, app, model, app.closed_loop, out)
        samples.update(per_scene)
        log.info("closed loop:\n%s", text)
        run.log_artifacts(csv, "closed_loop")
        return metrics

    log.info("closed loop: driving %d test scenes for %.0f s each, and the references (%s) on them",
             app.closed_loop.scenes, app.closed_loop.horizon_s, ", ".join(app.closed_loop.references))
    return _safely(run, "closed_loop", "closed loop", work, at)


def _interpret(run, model, app, test_ds, out: Path, maps: dict, at: int, samples: dict) -> dict[str, float]:
    """The interpretability artifacts (ablate/interpret/) and their scores; the deletions' per-scene values join
    `samples`, for the claims' paired tests."""
    from ablate.data.cache import split_world
    from ablate.interpret import interpret

    def work() -> dict[str, float]:
        t0 = time.perf_counter()
        scores = interpret(model, split_world(app.world, app.data, "test"), app.raster, app.interpret, test_ds, out,
                           Path(app.data.root) / "interpret", maps or None, samples, world_scenes=app.data.causes_known)
        run.log_artifacts(out, "interpret")
        scores["time.interpret_s"] = time.perf_counter() - t0  # drawing, writing and logging included
        return scores

    log.info("interpretability: panels, attention over time, counterfactual pairs and failure cases on the test split")
    return _safely(run, "interpret", "interpretability", work, at)


def _mark(path: Path, status: str) -> None:
    """The job's own word on how it ended, in its folder: the sweep counts the jobs that did not say `finished`
    (a store that refused every write leaves no FAILED run to count)."""
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(status[:2000] + "\n")


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def _app(cfg: DictConfig) -> None:
    from ablate.engine import NonFiniteLoss
    from ablate.tracking import TrackingError

    status = Path(HydraConfig.get().runtime.output_dir) / JOB_STATUS
    try:
        run_job(cfg)
        _mark(status, "finished")
    except (ConfigError, TrackingError, NonFiniteLoss, OSError, ValueError) as err:
        _mark(status, f"failed: {err}")
        if HydraConfig.get().mode == RunMode.MULTIRUN:
            # the run is FAILED with its traceback; the sweep goes on and its report lists the failure
            log.error("job %s failed: %s", HydraConfig.get().job.num, err)
            return
        print(f"ablate-train: error: {err}", file=sys.stderr)
        sys.exit(2)
    except Exception as err:
        _mark(status, f"failed: {err.__class__.__name__}: {err}")
        if HydraConfig.get().mode == RunMode.MULTIRUN:
            log.exception("job %s failed: %s", HydraConfig.get().job.num, err)
            return
        import traceback

        where = Path(HydraConfig.get().runtime.output_dir) / "traceback.txt"  # the run has it too (FAILED)
        with contextlib.suppress(OSError):
            where.parent.mkdir(parents=True, exist_ok=True)
            where.write_text("".join(traceback.format_exception(err)))
        first = (str(err).strip().splitlines() or [""])[0][:300]
        print(f"ablate-train: error: the run crashed: {err.__class__.__name__}: {first} (its traceback: {where}; "
              "the run ended FAILED)", file=sys.stderr)
        sys.exit(1)


@contextlib.contextmanager
def sigterm_interrupts():
    """While in the block, SIGTERM (a `kill`, a container stop, a scheduler's cancel) interrupts like Ctrl-C: the
    run in progress ends KILLED with its metrics flushed instead of staying RUNNING. Under SLURM submitit owns the
    signals (its preemption handler requeues the job); off the main thread the launcher's handling applies."""
    import signal
    import threading

    def stop(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    if os.environ.get("SLURM_JOB_ID") or threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


def main() -> None:
    argv = sys.argv[1:]
    if any(a in ("--help", "-h") for a in argv):
        print((__doc__ or "").strip() + "\n\nHydra's own help follows.\n")
    if not any(a in ("--help", "-h", "--cfg", "-c", "--info", "--hydra-help") for a in argv):
        preflight(argv)
        os.environ[SWEPT_ENV] = ",".join(sorted({v[0].partition("=")[0].lstrip("+~") for v in expand(argv)[2] if v}))
    try:
        with sigterm_interrupts():
            _app()
    except KeyboardInterrupt:  # the jobs' runs ended KILLED; so does the sweep's parent, without a report
        parent = os.environ.get(PARENT_ENV)
        if parent:
            from ablate.sweep.callbacks import REPORTED

            REPORTED.add(parent)
            with contextlib.suppress(Exception):
                tracking.end_run(tracking.open_store(load(expand(argv)[0]).tracking), parent, "KILLED")
        print("ablate-train: interrupted: the runs in progress ended KILLED; the same command trains what is missing "
              "(a job in the same folder resumes from its snapshot)", file=sys.stderr)
        sys.exit(130)
    finally:  # Hydra skips on_multirun_end when a launcher's job died hard: the report must not depend on it
        parent = os.environ.get(PARENT_ENV)
        from ablate.sweep.callbacks import REPORTED, finish_sweep

        if parent and parent not in REPORTED:
            try:
                finish_sweep(load(expand(argv)[0]).tracking, parent)
            except Exception as err:  # never mask what stopped Hydra
                log.error("could not write the sweep's report: %s", err)
    from ablate.sweep.callbacks import UNFINISHED

    if UNFINISHED:  # the sweep went on past its failed jobs; its exit status still says they failed
        n = sum(UNFINISHED.values())
        print(f"ablate-train: {n} job(s) of the sweep did not finish (the report lists them with their errors); "
              "fix the cause and run the same command again: it trains only what is missing", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
