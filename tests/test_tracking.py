"""MLflow tracking on a real embedded sqlite store: parents and children, batches, failures, skip-finished."""

import subprocess
import sys

import pytest

from ablate.tracking import (
    TrackingConfig,
    TrackingError,
    end_run,
    finished_run,
    job_run,
    open_store,
    resolve_uri,
    start_parent,
)


@pytest.fixture
def store(tmp_path):
    return open_store(TrackingConfig(root=str(tmp_path / "runs"), experiment="test"))


def test_default_uri_is_absolute_sqlite_under_the_root(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    uri = resolve_uri(TrackingConfig(root="runs"))
    assert uri == f"sqlite:///{tmp_path / 'runs' / 'mlflow.db'}"


@pytest.mark.parametrize("given", ["uri", "root"])
def test_artifacts_beside_the_database_never_in_the_working_folder(tmp_path, monkeypatch, given):
    """MLflow's default puts a database's artifacts in ./mlruns of whatever folder the job runs from."""
    cwd, db = tmp_path / "cwd", tmp_path / "elsewhere" / "mlflow.db"
    cwd.mkdir()
    db.parent.mkdir()
    monkeypatch.chdir(cwd)
    cfg = TrackingConfig(uri=f"sqlite:///{db}") if given == "uri" else TrackingConfig(root=str(db.parent))
    s = open_store(cfg)
    with job_run(s, "job", {}) as run:
        run.log_text("hello", "note.txt")
    uri = s.client.get_run(run.run_id).info.artifact_uri
    assert uri.startswith((db.parent / "artifacts").as_uri()), uri
    assert (db.parent / "artifacts").is_dir() and list(cwd.iterdir()) == []


def test_parent_with_children_batches_and_params(store):
    parent = start_parent(store, "sweep", {"ablate.sweep": "x"})
    for k in range(2):
        with job_run(store, f"job{k}", {"ablate.variant": "AB"[k], "ablate.config_hash": f"h{k}"}, parent, flush_every=7) as run:
            run.log_params({"model.attention": "mlp", "trainer.steps": 3})
            for step in range(1, 21):
                run.log_metrics({"train/loss": 1.0 / step, "train/lr": 0.1}, step)
            run.log_metrics({"test/ade": 0.5 + k}, 20)
    end_run(store, parent)
    children = store.client.search_runs([store.experiment_id], f"tags.mlflow.parentRunId = '{parent}'")
    assert sorted(r.data.tags["ablate.variant"] for r in children) == ["A", "B"]
    assert all(r.info.status == "FINISHED" for r in children)
    for r in children:
        hist = store.client.get_metric_history(r.info.run_id, "train.loss")
        assert [m.step for m in sorted(hist, key=lambda m: m.step)] == list(range(1, 21))
        assert r.data.params["trainer.steps"] == "3"
    assert finished_run(store, "h1") is not None and finished_run(store, "nope") is None


def test_a_failing_job_ends_failed_with_its_traceback(store, tmp_path):
    with pytest.raises(ZeroDivisionError):
        with job_run(store, "bad", {"ablate.config_hash": "bad"}) as run:
            run.log_metrics({"train/loss": 1.0}, 1)
            _ = 1 / 0
    with job_run(store, "good", {"ablate.config_hash": "good"}) as run:  # no stale active run leaks in
        run.log_metrics({"train/loss": 2.0}, 1)
    runs = {r.info.run_name: r for r in store.client.search_runs([store.experiment_id])}
    assert runs["bad"].info.status == "FAILED" and runs["good"].info.status == "FINISHED"
    assert "ZeroDivisionError" in runs["bad"].data.tags["ablate.error"]
    path = store.client.download_artifacts(runs["bad"].info.run_id, "traceback.txt", str(tmp_path))
    assert "1 / 0" in open(path).read()
    assert finished_run(store, "bad") is None  # a failed run is retrained
    assert store.client.get_metric_history(runs["bad"].info.run_id, "train.loss")[0].value == 1.0  # nothing lost


def test_a_dead_server_fails_fast_with_one_line():
    code = ("from ablate.tracking import TrackingConfig, open_store\n"
            "open_store(TrackingConfig(uri='http://127.0.0.1:9', timeout_s=2))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode != 0
    assert "tracking server http://127.0.0.1:9 is unreachable" in res.stderr and "fix tracking.uri" in res.stderr


def test_an_unwritable_root_is_refused():
    with pytest.raises(TrackingError, match="cannot write the tracking store under /proc/ablate-runs"):
        resolve_uri(TrackingConfig(root="/proc/ablate-runs"))


@pytest.mark.slow
def test_two_processes_creating_one_fresh_store_at_once_both_succeed(tmp_path):
    """A fresh sqlite store is created and migrated once: concurrent first users take turns (without the lock,
    MLflow's migrations collide: `duplicate column name: step`, `table ... already exists`)."""
    code = ("import sys; from ablate.tracking import TrackingConfig, open_store; "
            "s = open_store(TrackingConfig(root=sys.argv[1], experiment='x')); print(s.experiment_id)")
    for attempt in range(3):
        root = tmp_path / f"runs{attempt}"
        procs = [subprocess.Popen([sys.executable, "-c", code, str(root)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for _ in range(3)]
        outs = [p.communicate(timeout=600) for p in procs]
        assert all(p.returncode == 0 for p in procs), [err[-1500:] for _, err in outs]
        assert len({out.strip() for out, _ in outs}) == 1  # one experiment, the same id for all


def test_two_jobs_logging_one_new_dataset_at_once_both_link_it(store, tmp_path, monkeypatch):
    """MLflow looks a dataset up and inserts it if missing; the job that loses the race between two processes
    gets the unique key's error from its insert. Here the winner logs while the loser's first call fails so."""
    from mlflow.exceptions import MlflowException

    folder = tmp_path / "cache" / "train-abc123"
    with job_run(store, "winner", {}) as winner, job_run(store, "loser", {}) as loser:
        real, calls = store.client.log_inputs, []

        def lost_race(run_id, inputs):
            calls.append(run_id)
            if len(calls) == 1:
                winner.log_datasets({"train": (folder, "seeds 0-9")})
                raise MlflowException("(sqlite3.IntegrityError) UNIQUE constraint failed: datasets.experiment_id, "
                                      "datasets.name, datasets.digest")
            return real(run_id, inputs)

        monkeypatch.setattr(store.client, "log_inputs", lost_race)
        loser.log_datasets({"train": (folder, "seeds 0-9")})
        monkeypatch.setattr(store.client, "log_inputs", lambda *a: (_ for _ in ()).throw(MlflowException("boom")))
        with pytest.raises(TrackingError, match="stopped taking run .*boom"):  # any other error: one line, no retry
            loser.log_datasets({"val": (folder, "seeds 10-11")})
    for run in (winner, loser):
        assert [d.dataset.digest for d in store.client.get_run(run.run_id).inputs.dataset_inputs] == ["abc123"]
