"""Hydra callbacks: the sweep's store, experiment and parent run exist before any job starts; the report
is written when the sweep ends (jobs record their own failures and return, so the end is always reached)."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from ablate.identity import PARENT_ENV, git_commit

log = logging.getLogger("ablate.sweep")
REPORTED: set[str] = set()  # the sweeps whose report this process wrote (on_multirun_end, or ablate-train's exit)
UNFINISHED: dict[str, int] = {}  # of those, the sweeps with jobs that did not finish: parent -> how many
SWEEP_DIRS: dict[str, Path] = {}  # parent -> the sweep's folder (its jobs' folders, each with its JOB_STATUS)
JOB_STATUS = "job_status"  # written by each job in its folder: "finished", or "failed: <why>"


def _tracking(config: DictConfig):
    from ablate.config import container
    from ablate.tracking import TrackingConfig

    return TrackingConfig(**container(config.tracking))


class SweepCallback(Callback):
    """Hydra turns a callback's exception into a warning; `ablate-train` checks the store before Hydra starts."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from ablate import tracking

        cfg = _tracking(config)
        store = tracking.open_store(cfg)  # creates the sqlite file once, before parallel jobs
        for run_id, reason in tracking.end_orphans(store, cfg.stale_after_s):  # what killed sweeps left RUNNING
            log.warning("run %s ended KILLED: %s", run_id, reason)
        sweep_dir = Path(config.hydra.sweep.dir)
        overrides = " ".join(config.hydra.overrides.task)
        name = f"{config.hydra.runtime.choices.get('experiment') or 'sweep'} {time.strftime('%Y-%m-%d %H:%M')}"
        try:
            parent = tracking.start_parent(store, name, {"ablate.sweep_dir": str(sweep_dir.absolute()),
                                                         "ablate.overrides": overrides[:5000],
                                                         "ablate.git_commit": git_commit()})
        except Exception as err:  # no parent run, no job could log either: stop before any job starts
            import sys

            print(f"ablate-train: error: the tracking store {store.uri} refused to create the sweep's run "
                  f"({tracking.first_line(err)[:300]}); a user that may only read cannot run a sweep: ask for EDIT "
                  "on the experiment or use another tracking.uri", file=sys.stderr)
            sys.exit(2)  # not an Exception: Hydra passes it on instead of turning it into a warning
        os.environ[PARENT_ENV] = parent  # inherited by the jobs, in this process or the launcher's workers
        sweep_dir.mkdir(parents=True, exist_ok=True)
        (sweep_dir / "parent_run_id").write_text(parent + "\n")
        SWEEP_DIRS[parent] = sweep_dir
        log.info("sweep parent run %s in %s", parent, store.uri)
        from ablate.sweep.launchers import attach_ray

        attach_ray(config)
        try:  # the data every job shares, built once here on every core (jobs that sweep the data build their own)
            from ablate.config import to_object
            from ablate.data import build_all

            job = OmegaConf.masked_copy(config, [str(k) for k in config.keys() if k != "hydra"])
            app = to_object(job)
            build_all(app.world, app.raster, app.data, progress=True)
        except Exception as err:  # a bad base config: each job reports it and fails on its own
            log.warning("could not build the sweep's data up front: %s", err)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        parent = os.environ.get(PARENT_ENV)
        if not parent:
            return
        finish_sweep(_tracking(config), parent)


def finish_sweep(cfg, parent: str) -> None:
    """Write the report and end the parent run (once: from on_multirun_end, or from ablate-train when
    Hydra stopped before reaching it)."""
    from ablate import tracking
    from ablate.report.render import write_report

    if parent in REPORTED:
        return
    REPORTED.add(parent)
    unfinished = unfinished_jobs(SWEEP_DIRS.get(parent))
    if unfinished:  # counted before the store is asked: a store that refuses writes has no FAILED run to show
        UNFINISHED[parent] = len(unfinished)
        log.error("jobs that did not finish, by their overrides:\n%s", "\n".join(f"- {j}" for j in unfinished))
    store = tracking.open_store(cfg)
    rep = write_report(store, parent, Path(cfg.root) / "reports")
    print(rep.markdown)
    if rep.failed or unfinished:
        UNFINISHED[parent] = max(len(rep.failed), len(unfinished))
    tracking.end_run(store, parent, "FAILED" if UNFINISHED.get(parent) else "FINISHED")
    page = rep.paths.get("html")
    minutes = tracking.get_run(store, parent).wall_min
    ade = {v: c["test.ade"].mean for v, c in rep.rows.items() if c["test.ade"].n}
    top = min(ade, key=lambda v: ade[v]) if ade else None
    print(f"ablate-train: sweep {parent}: {len(rep.runs) - len(rep.failed)} of {len(rep.runs)} runs finished in "
          f"{minutes:.1f} min" + (f"; best test ADE {ade[top]:.3f} m ({top})" if top else "") + "; "
          + (f"its page: {page}; " if page else "") + "`make ui` shows it (http://127.0.0.1:5000)")


def unfinished_jobs(sweep_dir: Path | None) -> list[str]:
    """The sweep's job folders whose job did not end `finished` (failed, or never got to say: killed, or a store
    that refused it)."""
    if sweep_dir is None or not sweep_dir.is_dir():
        return []
    out = []
    for job in sorted(p for p in sweep_dir.iterdir() if (p / ".hydra").is_dir()):
        status = (job / JOB_STATUS).read_text().strip() if (job / JOB_STATUS).exists() else "no status"
        if status != "finished":
            overrides = job / ".hydra" / "overrides.yaml"  # the job's own configuration, which names it
            what = " ".join(OmegaConf.load(overrides)) if overrides.exists() else ""
            out.append(f"{job.name}{f' ({what})' if what else ''}: {status[:300]}")
    return out
