"""MLflow tracking: the one module that imports mlflow (lazily: it costs over a second), so one module past
300 lines: everything that speaks to the store is here.

- The default store is an absolute sqlite URI under the runs folder (MLflow 3 resolves a relative one
  against the current directory, and refuses the plain file store).
- `open_store` creates the database and the experiment once, in the launching process: parallel jobs
  opening a fresh sqlite file would race through its migrations.
- `job_run` is a `with` block: a job that raises ends FAILED with its traceback attached, and the next
  job in the same process never inherits an active run.
- Step metrics are buffered and sent with `log_batch` (one `log_metric` costs milliseconds on sqlite).
- `finished_run` finds a FINISHED run with the same config hash, so a re-run sweep trains only what is missing.
"""

from __future__ import annotations

import contextlib
import os
import re
import time
import traceback
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from ablate.fs import ensure_writable, locked
from ablate.identity import Finished, Prior, code_digest, me, owner_alive


class TrackingError(RuntimeError):
    """The tracking store cannot be used, phrased in one line with what to do."""


@dataclass
class TrackingConfig:
    RANGES: ClassVar[dict[str, str]] = {"timeout_s": "> 0", "flush_every": ">= 1", "stale_after_s": "> 0"}
    uri: str | None = None  # None: sqlite:///<runs>/mlflow.db ; or http(s)://host:port of a server
    root: str = "runs"
    experiment: str = "ablate"
    timeout_s: float = 5.0  # a dead server fails fast instead of MLflow's minutes of retries
    flush_every: int = 200  # buffered step metrics per log_batch
    stale_after_s: float = 3600.0  # a RUNNING run of another host with no heartbeat for this long is an orphan


SCHEMES = ("sqlite", "http", "https", "postgresql", "mysql", "mssql")  # what MLflow 3 tracks to (no plain files)


def _scheme(uri: str) -> str:
    """sqlite, http, postgresql, ... ('' for none); a driver suffix (postgresql+psycopg2) is dropped."""
    return uri.split(":", 1)[0].split("+", 1)[0].lower() if ":" in uri else ""


def resolve_uri(cfg: TrackingConfig) -> str:
    if cfg.uri:
        scheme = _scheme(cfg.uri)
        if scheme not in SCHEMES:
            raise TrackingError(f"tracking.uri {cfg.uri!r} has an unsupported scheme {scheme or '(none)'!r}; use "
                                "sqlite:////abs/path/mlflow.db, http(s)://host:port (an MLflow server) or a database "
                                "URI such as postgresql+psycopg2://user:pw@host/db")
        if scheme == "sqlite":
            _check_sqlite(Path(cfg.uri.split(":///", 1)[-1]))
        return cfg.uri
    root = Path(cfg.root).expanduser().absolute()
    try:
        ensure_writable(root)
    except OSError as err:
        raise TrackingError(f"cannot write the tracking store under {root} ({err.strerror}); "
                            "set tracking.root to a writable folder or tracking.uri to a server") from None
    _check_sqlite(root / "mlflow.db")
    return f"sqlite:///{root / 'mlflow.db'}"


def _check_sqlite(path: Path) -> None:
    """A file that exists must be a writable SQLite database (MLflow would print a traceback for anything else)."""
    if path.is_dir():
        raise TrackingError(f"the tracking store {path} is a folder, not an SQLite file; point tracking.uri at a file")
    if path.exists() and path.stat().st_size:
        with open(path, "rb") as f:
            if f.read(16) != b"SQLite format 3\x00":
                raise TrackingError(f"the tracking store {path} exists but is not an SQLite database; move it away or "
                                    "set tracking.root (or tracking.uri) to another place")
        if not os.access(path, os.W_OK):  # MLflow would fail at the first run it creates, with a traceback
            raise TrackingError(f"the tracking store {path} is read-only; make it writable (or work on a writable copy) "
                                "or set tracking.root (or tracking.uri) to another place")


def _check_not_emptied(path: Path) -> None:
    """An empty (0-byte) store file is a store that lost its contents, not a new one: MLflow would silently make a
    new, empty store of it and every run it held would seem never to have existed."""
    if path.is_file() and path.stat().st_size == 0:
        raise TrackingError(f"the tracking store {path} is an empty file (0 bytes), not a new store; restore it from a "
                            "backup, or delete it to start a new, empty store")


def _bounded_http(cfg: TrackingConfig) -> None:
    """Short, bounded retries for every MLflow HTTP call of this process."""
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "1")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "0")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", str(int(max(1, cfg.timeout_s))))


def check_reachable(uri: str, timeout_s: float) -> None:
    if not uri.startswith(("http://", "https://")):
        return
    try:
        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout_s) as r:
            if r.status != 200:
                raise TrackingError(f"tracking server {uri} answered {r.status} on /health; check tracking.uri")
    except (urllib.error.URLError, OSError, ValueError) as err:
        reason = getattr(err, "reason", err)
        raise TrackingError(f"tracking server {uri} is unreachable ({reason}); start it or fix tracking.uri") from None


@dataclass
class Store:
    client: Any  # mlflow.MlflowClient
    uri: str
    experiment_id: str


def open_store(cfg: TrackingConfig) -> Store:
    """Create (or open) the store and the experiment. Call once, before parallel jobs start."""
    uri = resolve_uri(cfg)
    _bounded_http(cfg)
    check_reachable(uri, cfg.timeout_s)
    from mlflow import MlflowClient

    # a fresh sqlite file is created and migrated by its first user: two sweeps started at once on one store
    # would race through the migrations (duplicate columns, existing tables), so they take turns here
    guard = contextlib.nullcontext() if not uri.startswith("sqlite:") else locked(Path(uri.split(":///", 1)[-1]).parent)
    try:
        with guard:
            if uri.startswith("sqlite:"):  # under the lock: a store being created by another process is whole here
                _check_not_emptied(Path(uri.split(":///", 1)[-1]))
            client = MlflowClient(tracking_uri=uri)
            _ = client._tracking_client.store  # the store (and its migrations) is built here, under the lock
            exp = client.get_experiment_by_name(cfg.experiment)
            if exp is not None:
                exp_id = exp.experiment_id
            else:
                exp_id = client.create_experiment(cfg.experiment, artifact_location=artifact_root(cfg, uri))
    except TrackingError:
        raise
    except Exception as err:  # MLflow raises many kinds; the message is what the user needs
        if "error code 401" in str(err):
            raise TrackingError(f"the tracking server {uri} refused the credentials (MLFLOW_TRACKING_USERNAME, "
                                "MLFLOW_TRACKING_PASSWORD): set them to a user of that server") from None
        raise TrackingError(f"cannot open the tracking store {uri}: {first_line(err)}") from None
    return Store(client, uri, exp_id)


def artifact_root(cfg: TrackingConfig, uri: str) -> str | None:
    """Where a new experiment keeps its artifacts: a server decides for itself (None); a database the job opens
    directly keeps them beside an sqlite file, or under tracking.root, never in ./mlruns of whatever folder
    the job runs from (MLflow's default)."""
    if _scheme(uri) in ("http", "https"):
        return None
    if _scheme(uri) == "sqlite":
        return (Path(uri.split(":///", 1)[-1]).parent / "artifacts").absolute().as_uri()
    return (Path(cfg.root).expanduser().absolute() / "artifacts").as_uri()


def first_line(err: BaseException) -> str:
    """MLflow's errors span many lines (a request, a traceback of the server's): the first says what failed."""
    text = str(err).strip()
    return text.splitlines()[0] if text else err.__class__.__name__


def owner_tags() -> dict[str, str]:
    """Who trains a run: host, pid and start of this process, a heartbeat, and the SLURM job where there is one."""

    tags = {"ablate.owner": me(), "ablate.heartbeat": f"{time.time():.0f}"}
    if os.environ.get("SLURM_JOB_ID"):
        tags["ablate.slurm_job_id"] = os.environ["SLURM_JOB_ID"]
    return tags


def start_parent(store: Store, name: str, tags: dict[str, str]) -> str:
    run = store.client.create_run(store.experiment_id, run_name=name,
                                  tags={**tags, **owner_tags(), "ablate.role": "sweep"})
    return run.info.run_id


def _alive(run, stale_after_s: float) -> bool:

    beat = run.data.tags.get("ablate.heartbeat")  # a run of an older version has none: its start counts
    beat_s = float(beat) if beat else run.info.start_time / 1000
    return owner_alive(run.data.tags.get("ablate.owner"), beat_s, stale_after_s)


def end_orphans(store: Store, stale_after_s: float) -> list[tuple[str, str]]:
    """End KILLED every RUNNING run whose owner is gone (a process of this host that no longer exists, or no
    heartbeat for stale_after_s): what a killed sweep leaves behind. A sweep's parent is alive while its owner
    or any of its RUNNING children is. -> [(run id, reason)]."""
    running = store.client.search_runs([store.experiment_id], "attributes.status = 'RUNNING'", max_results=5000)
    alive = {r.info.run_id for r in running if _alive(r, stale_after_s)}
    alive |= {r.data.tags["mlflow.parentRunId"] for r in running
              if r.info.run_id in alive and "mlflow.parentRunId" in r.data.tags}
    ended = []
    for r in running:
        if r.info.run_id in alive:
            continue
        r = store.client.get_run(r.info.run_id)  # the search is a snapshot: the run may have ended since, and its
        if r.info.status != "RUNNING" or _alive(r, stale_after_s):  # process with it - a FINISHED run stays so
            continue
        owner = r.data.tags.get("ablate.owner", "an unknown process")
        reason = (f"orphaned: its owner {owner} is gone (found {time.strftime('%Y-%m-%d %H:%M:%S')} by "
                  f"{os.uname().nodename}); a rerun of the sweep trains it again")
        store.client.set_tag(r.info.run_id, "ablate.error", reason)
        store.client.set_tag(r.info.run_id, "ablate.killed_reason", reason)
        store.client.set_terminated(r.info.run_id, status="KILLED")
        ended.append((r.info.run_id, reason))
    return ended


def end_run(store: Store, run_id: str, status: str = "FINISHED") -> None:
    store.client.set_terminated(run_id, status=status)


def reuse_run(store: Store, source_id: str, name: str, tags: dict[str, str], parent_id: str) -> str:
    """A FINISHED child of `parent_id` carrying the final metrics of an earlier run (a skipped job)."""
    from mlflow.entities import Metric

    src = store.client.get_run(source_id)
    run = store.client.create_run(store.experiment_id, run_name=name, tags={**tags, "mlflow.parentRunId": parent_id})
    now = int(time.time() * 1000)
    metrics = [Metric(k, v, now, 0) for k, v in src.data.metrics.items()]
    for i in range(0, len(metrics), 1000):
        store.client.log_batch(run.info.run_id, metrics=metrics[i : i + 1000])
    end_run(store, run.info.run_id, "FINISHED")
    return run.info.run_id


def finished_run(store: Store, config_hash: str, code: str | None = None):
    """A FINISHED run with this config hash that was trained, not reused (an `identity.Finished`: one computed by the
    code `code` first), or None."""

    runs = store.client.search_runs([store.experiment_id],
                                    filter_string=f"tags.`ablate.config_hash` = '{config_hash}' and attributes.status = 'FINISHED'",
                                    max_results=50)
    trained = [r for r in runs if "ablate.reused_run" not in r.data.tags]
    if not trained:
        return None
    found = [(r, run_code(r.data.tags)) for r in trained]
    r, digest = next(((r, d) for r, d in found if d == code), found[0])
    return Finished(r.info.run_id, digest, r.data.tags.get("ablate.git_commit", "unknown"))


def run_code(tags: dict[str, str]) -> str | None:
    """The digest of the code that computed a run: its tag, or for a run from before the tag, its clean commit's."""

    if tags.get("ablate.code_digest"):
        return tags["ablate.code_digest"]
    commit = tags.get("ablate.git_commit", "")
    return code_digest(commit) if commit and "-dirty" not in commit and commit != "unknown" else None


# how SQLite and PostgreSQL word a broken unique key
DUPLICATE_KEY = re.compile(r"UNIQUE constraint failed|duplicate key value violates unique constraint")


class RunTracker:
    """The engine's Tracker: buffers step metrics and sends them in batches."""

    def __init__(self, store: Store, run_id: str, flush_every: int, logged: dict[str, int] | None = None) -> None:
        self.store, self.run_id, self.flush_every = store, run_id, flush_every
        self._buffer: list = []
        # a resumed run: per key, the last step its earlier incarnation logged; a training that resumes from an
        # older snapshot recomputes those steps, and they are not logged twice
        self._logged = logged or {}

    def log_metrics(self, values: dict[str, float], step: int) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        for k, v in values.items():
            key = k.replace("/", ".")
            if step > self._logged.get(key, -1):
                self._buffer.append(Metric(key, float(v), now, int(step)))
        if len(self._buffer) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        from mlflow.entities import RunTag

        beat = [RunTag("ablate.heartbeat", f"{time.time():.0f}")]  # the owner lives: see end_orphans
        for i in range(0, max(1, len(self._buffer)), 1000):  # MLflow's per-request limit
            self._send(self.store.client.log_batch, self.run_id, metrics=self._buffer[i : i + 1000],
                       tags=beat if i == 0 else [])
        self._buffer = []

    def log_params(self, params: dict[str, Any]) -> None:
        from mlflow.entities import Param

        items = [Param(k, str(v)[:6000]) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self._send(self.store.client.log_batch, self.run_id, params=items[i : i + 100])

    def log_artifact(self, path: Path | str, folder: str | None = None) -> None:
        self._send(self.store.client.log_artifact, self.run_id, str(path), folder)

    def log_artifacts(self, folder: Path | str, under: str | None = None) -> None:
        self._send(self.store.client.log_artifacts, self.run_id, str(folder), under)

    def set_tag(self, key: str, value: str) -> None:
        self._send(self.store.client.set_tag, self.run_id, key, value)

    def log_text(self, text: str, name: str) -> None:
        self._send(self.store.client.log_text, self.run_id, text, name)

    def log_datasets(self, splits: dict[str, tuple[Path, str]]) -> None:
        """The splits a run trains and is tested on, as MLflow dataset inputs (the runs table's Dataset column):
        split -> (cache folder, what it holds, e.g. its seed range). The digest is the cache key."""
        import json

        from mlflow.entities import Dataset, DatasetInput, InputTag

        inputs = [DatasetInput(Dataset(name=split, digest=Path(folder).name.rsplit("-", 1)[-1][:36], source_type="local",
                                       source=json.dumps({"uri": str(Path(folder).absolute()), "holds": holds})),
                               [InputTag("mlflow.data.context", split)])
                  for split, (folder, holds) in splits.items()]
        self._send(self._log_inputs, inputs)

    def _log_inputs(self, inputs: list) -> None:
        """MLflow looks a dataset up, then inserts it if missing: two jobs that log the same new split at once
        race, and the loser's insert breaks the table's unique key. Its retry finds the winner's row and links it."""
        from mlflow.exceptions import MlflowException

        for attempt in range(3):
            try:
                return self.store.client.log_inputs(self.run_id, inputs)
            except MlflowException as err:
                if attempt == 2 or not DUPLICATE_KEY.search(str(err)):
                    raise

    def _send(self, call, *args, **kwargs) -> None:
        """One call to the store; a store that stops answering mid-run (a dead server) fails the job in one line.
        Nothing is lost: the job's next start resumes this run from its snapshot, and the steps the store did not
        receive are trained and logged again (those it has are not logged twice)."""
        from mlflow.exceptions import MlflowException
        from requests.exceptions import RequestException

        try:
            call(*args, **kwargs)
        except (MlflowException, RequestException) as err:
            raise TrackingError(f"the tracking store {self.store.uri} stopped taking run {self.run_id}'s data "
                                f"({first_line(err)[:300]}); "
                                "bring it back and run the same command again: the job resumes from its snapshot") from None


def prior_run(store: Store, run_id: str, stale_after_s: float):
    """What the store knows of the run a job folder names (an `identity.Prior`), or None: deleted, or another store's."""

    try:
        r = store.client.get_run(run_id)
    except Exception:  # MLflow raises several kinds for a missing run
        return None
    # a SLURM job runs once at a time: a run of this very job id is its previous, preempted incarnation
    requeued = bool(os.environ.get("SLURM_JOB_ID")) and r.data.tags.get("ablate.slurm_job_id") == os.environ["SLURM_JOB_ID"]
    return Prior(run_id, r.info.status, r.data.tags.get("ablate.config_hash"), r.data.tags.get("mlflow.parentRunId"),
                 r.info.status == "RUNNING" and not requeued and _alive(r, stale_after_s), run_code(r.data.tags))


@contextlib.contextmanager
def job_run(store: Store, name: str, tags: dict[str, str], parent_id: str | None = None,
            flush_every: int = 200, resume: str | None = None) -> Iterator[RunTracker]:
    """A run that always ends: FINISHED, or FAILED (KILLED when interrupted) with the traceback attached and
    re-raised. `resume`: the id of this job's earlier, unfinished run, which is RUNNING again instead of a new one."""
    if parent_id:
        tags = {**tags, "mlflow.parentRunId": parent_id}
    tags = {**tags, **owner_tags()}
    if resume:
        for k, v in owner_tags().items():
            store.client.set_tag(resume, k, v)
        store.client.update_run(resume, status="RUNNING")
        with contextlib.suppress(Exception):
            store.client.delete_tag(resume, "ablate.error")
        earlier = store.client.get_run(resume).data
        store.client.set_tag(resume, "ablate.resumed", str(int(earlier.tags.get("ablate.resumed", "0")) + 1))
        logged = {k: max(m.step for m in store.client.get_metric_history(resume, k)) for k in earlier.metrics}
        run_id = resume
    else:
        run_id, logged = store.client.create_run(store.experiment_id, run_name=name, tags=tags).info.run_id, {}
    tracker = RunTracker(store, run_id, flush_every, logged)
    try:
        yield tracker
        tracker.flush()
    except BaseException as err:
        with contextlib.suppress(Exception):
            tracker.flush()
        with contextlib.suppress(Exception):
            tracker.log_text("".join(traceback.format_exception(err)), "traceback.txt")
            store.client.set_tag(run_id, "ablate.error", f"{err.__class__.__name__}: {err}"[:5000])
        with contextlib.suppress(Exception):  # a store that is down keeps the run RUNNING: its orphan is ended later
            end_run(store, run_id, "KILLED" if isinstance(err, (KeyboardInterrupt, SystemExit)) else "FAILED")
        raise
    end_run(store, run_id, "FINISHED")


def run_source(store: Store, run_id: str) -> dict:
    """What a results bundle keeps of the run that computed a result: its times, commit, identity tags, threads and
    metrics (a reused child's own tags name the job that reused it, not the code that computed it, and its metrics
    are the source's as they were when it was reused: a later `ablate-drive` logs to the source)."""
    r = get_run(store, run_id)
    return {"start_ms": r.start_ms, "end_ms": r.end_ms, "status": r.status, "metrics": dict(r.metrics),
            "tags": {k: v for k, v in r.tags.items() if k.startswith("ablate.")},
            "threads": int(float(r.params.get("job.threads", r.params.get("trainer.threads", 1))))}


def run_text(store: Store, run_id: str, artifact: str) -> str | None:
    """A run's text artifact (config.yaml, ...), or None when it has none."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        local = fetch_artifact(store, run_id, artifact, Path(tmp))
        return local.read_text() if local is not None else None


# -- reads: what the rest of ablate learns of the store, as plain records (no MLflow type leaves this module) -------

@dataclass(frozen=True)
class RunRecord:
    """One run as the store holds it."""

    run_id: str
    name: str
    status: str  # RUNNING, FINISHED, FAILED, KILLED
    start_ms: int
    end_ms: int  # start_ms while it runs
    tags: dict[str, str]
    params: dict[str, str]
    metrics: dict[str, float]

    @property
    def wall_min(self) -> float:
        return (self.end_ms - self.start_ms) / 60000


def _record(r) -> RunRecord:
    return RunRecord(r.info.run_id, r.info.run_name or "", r.info.status, r.info.start_time,
                     r.info.end_time or r.info.start_time, dict(r.data.tags), dict(r.data.params), dict(r.data.metrics))


def get_run(store: Store, run_id: str) -> RunRecord:
    """The run, or TrackingError when the store has no such run."""
    try:
        return _record(store.client.get_run(run_id))
    except Exception as err:  # MLflow raises several kinds for a missing run
        raise TrackingError(f"no run {run_id} in {store.uri}: {first_line(err)}; give a run id from the MLflow UI") from None


def sweep_children(store: Store, parent_id: str, finished_only: bool = False) -> list[RunRecord]:
    """The runs of a sweep (its parent's children), oldest first."""
    where = f"tags.mlflow.parentRunId = '{parent_id}'" + (" and attributes.status = 'FINISHED'" if finished_only else "")
    runs = store.client.search_runs([store.experiment_id], where, order_by=["attributes.start_time ASC"], max_results=5000)
    return [_record(r) for r in runs]


def sweeps(store: Store) -> list[str]:
    """The ids of the sweeps' parent runs, the latest first."""
    runs = store.client.search_runs([store.experiment_id], "tags.`ablate.role` = 'sweep'",
                                    order_by=["attributes.start_time DESC"], max_results=5000)
    return [r.info.run_id for r in runs]


def latest_sweep(store: Store) -> str | None:
    """The id of the latest sweep's parent run, or None when the experiment has none."""
    return next(iter(sweeps(store)), None)


def artifact_names(store: Store, run_id: str, folder: str | None = None) -> set[str]:
    """The artifact paths at the top of a run (or of one of its folders); none for a run this store does not hold (a
    bundle pools the runs of several stores)."""
    from mlflow.exceptions import MlflowException

    try:
        return {a.path for a in store.client.list_artifacts(run_id, folder)}
    except MlflowException as err:
        if err.error_code != "RESOURCE_DOES_NOT_EXIST":
            raise
        return set()


def fetch_artifact(store: Store, run_id: str, path: str, into: Path) -> Path | None:
    """A run's artifact (a file or a folder) downloaded under `into`, or None when the run has none at `path`."""
    try:
        return Path(store.client.download_artifacts(run_id, path, str(into)))
    except Exception:  # MLflow raises several kinds for a missing artifact
        return None


def add_to_run(store: Store, run_id: str, metrics: dict[str, float] | None = None, files: list[Path] | None = None,
               folder: str | None = None) -> None:
    """Log metrics (step 0) and files (under `folder`) to a run that may have ended (a sweep's parent)."""
    for k, v in (metrics or {}).items():
        store.client.log_metric(run_id, k, v)
    for f in files or []:
        store.client.log_artifact(run_id, str(f), folder)
