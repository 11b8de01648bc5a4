"""The fault suite: kill -9 at points across a sweep, SIGTERM, a full disk, concurrent sweeps on one fresh store.
After each fault nothing is lost or mixed: the same command completes the sweep, and the store holds exactly one
FINISHED trained run per config, no RUNNING run, and passes SQLite's integrity check."""

import os
import random
import resource
import signal
import sqlite3
import time
from pathlib import Path

import pytest
import torch

import helpers.train
from helpers.process import Running, run
from helpers.train import store

pytestmark = pytest.mark.slow

TINY = [*helpers.train.TINY, "interpret.counterfactuals=2", "interpret.episodes=1"]
SWEEP = ["-m", "variant=A,B,F", "seed=0", *TINY]  # three jobs, one launcher process: a kill stops all of it


def check_store(tmp: Path, jobs: int) -> list:
    """One FINISHED trained run per config hash (jobs of them), nothing RUNNING, an intact database; every
    finished run's checkpoint loads. -> the finished runs."""
    db = tmp / "runs" / "mlflow.db"
    assert sqlite3.connect(db).execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    s = store(tmp)
    runs = s.client.search_runs([s.experiment_id], max_results=1000)
    assert not [r.info.run_name for r in runs if r.info.status == "RUNNING"]
    trained = [r for r in runs if r.data.tags.get("ablate.role") != "sweep" and "ablate.reused_run" not in r.data.tags]
    finished = [r for r in trained if r.info.status == "FINISHED"]
    hashes = [r.data.tags["ablate.config_hash"] for r in finished]
    assert len(hashes) == len(set(hashes)) == jobs, sorted((r.info.run_name, r.info.status) for r in trained)
    for r in finished:
        path = s.client.download_artifacts(r.info.run_id, "checkpoint/model.pt", str(tmp / "check" / r.info.run_id))
        assert torch.load(path, weights_only=True)  # whole, not half-written
        steps = [m.step for m in s.client.get_metric_history(r.info.run_id, "train.loss")]
        assert sorted(steps) == [1, 2, 3], (r.info.run_name, steps)  # one training, no step twice
    return finished


# (what the kill waits for in the output, the range of the seeded delay after it): data build, training,
# evaluation and checkpoint, interpretability, the report
KILLS = [("sweep parent run", (0.0, 0.3)), ("building train", (0.0, 0.2)), ("#0 :", (0.1, 0.5)),
         ("#0 :", (0.6, 1.4)), ("#1 :", (0.3, 1.5)), ("#2 :", (0.2, 0.8)), ("#2 :", (1.0, 2.0)),
         ("Downloading artifacts", (0.0, 0.4))]


@pytest.mark.parametrize("trial", range(len(KILLS)), ids=[f"{m.strip(' :')}+{lo}-{hi}s" for m, (lo, hi) in KILLS])
def test_kill_9_anywhere_then_the_same_command_completes_the_sweep(tmp_path, trial):
    marker, (lo, hi) = KILLS[trial]
    victim = Running(tmp_path, SWEEP)
    assert victim.wait_for(marker), victim.output[-3000:]
    time.sleep(random.Random(trial).uniform(lo, hi))
    os.killpg(victim.proc.pid, signal.SIGKILL)
    rc = victim.finish()
    assert rc == -signal.SIGKILL, f"the sweep ended by itself before the kill (exit {rc}): move the kill point"
    rc, out = run(tmp_path, SWEEP)
    assert rc == 0, out[-3000:]
    check_store(tmp_path, jobs=3)
    # the report, printed once, each configuration at one seed
    assert out.count("| configuration | n | ADE (m) |") == 1, out[-3000:]
    assert all(f"| {v} | 1 | " in out for v in "ABF"), out[-3000:]


def test_sigterm_ends_the_run_killed_and_the_next_run_resumes_it(tmp_path):
    args = ["variant=A", *TINY, "trainer.steps=300", "trainer.eval_every=300", "trainer.snapshot_every=5",
            "hydra.run.dir=runs/job", "interpret.enabled=false"]
    victim = Running(tmp_path, args)
    end = time.monotonic() + 600
    while not (tmp_path / "runs" / "job" / "snapshot.pt").exists():
        assert victim.proc.poll() is None and time.monotonic() < end, victim.output[-3000:]
        time.sleep(0.02)
    victim.proc.send_signal(signal.SIGTERM)  # what `kill` sends
    assert victim.finish() == 130, victim.output[-3000:]
    assert "interrupted: the runs in progress ended KILLED" in victim.output
    s = store(tmp_path)
    (killed,) = s.client.search_runs([s.experiment_id])
    assert killed.info.status == "KILLED"
    logged_before = len(s.client.get_metric_history(killed.info.run_id, "train.loss"))
    assert 0 < logged_before < 300
    rc, out = run(tmp_path, args)
    assert rc == 0, out[-3000:]
    (resumed,) = s.client.search_runs([s.experiment_id])
    assert resumed.info.run_id == killed.info.run_id and resumed.info.status == "FINISHED"
    assert resumed.data.tags["ablate.resumed"] == "1"
    steps = [m.step for m in s.client.get_metric_history(resumed.info.run_id, "train.loss")]
    assert sorted(steps) == list(range(1, 301))  # every step once: none lost, none logged twice


@pytest.fixture
def file_size_limit():
    """Lower the soft RLIMIT_FSIZE for a block (a full disk, as far as the writer can tell: EFBIG)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)

    class Limit:
        def __call__(self, nbytes: int):
            resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, hard))
            return self

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))

    yield Limit()
    resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def test_a_full_disk_while_writing_a_checkpoint_keeps_the_previous_one(tmp_path, file_size_limit):
    from ablate.checkpoint import load_checkpoint, save_checkpoint
    from ablate.config import model_config
    from ablate.models import build_model
    from ablate.raster import RasterConfig
    from ablate.world import WorldConfig

    def model(seed):
        torch.manual_seed(seed)
        return build_model(model_config("A", "model/feature_net=debug"), RasterConfig(), WorldConfig())

    first, second, path = model(0), model(1), tmp_path / "model.pt"
    save_checkpoint(first, path)
    with file_size_limit(4096), pytest.raises(OSError) as err:
        save_checkpoint(second, path)
    message = str(err.value)
    assert "\n" not in message and f"cannot write {path}" in message and "the previous file is intact" in message
    loaded = model(2)
    load_checkpoint(loaded, path)
    assert all(torch.equal(a, b) for a, b in zip(first.state_dict().values(), loaded.state_dict().values()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.pt"]  # no half-written file left beside it


def test_a_full_disk_while_building_the_cache_leaves_nothing_half_written(tmp_path, file_size_limit):
    from ablate.data.cache import SplitConfig, build, check
    from ablate.raster import RasterConfig
    from ablate.world import WorldConfig

    w, r, split = WorldConfig(), RasterConfig(), SplitConfig(0, 8)
    root = tmp_path / "cache"
    root.mkdir()
    with file_size_limit(64 * 1024), pytest.raises(OSError) as err:
        build(w, r, split, root, "train", workers=1, progress=False)
    assert "\n" not in str(err.value) and f"cannot write the dataset cache under {root}" in str(err.value)
    assert list(root.iterdir()) == []  # no partial cache for a later run to read
    path = build(w, r, split, root, "train", workers=1, progress=False)  # space again: it builds, whole
    assert check(path, path.name.rsplit("-", 1)[-1]) is None


def test_four_sweeps_at_once_on_one_fresh_store_all_complete_with_every_metric(tmp_path):
    sweeps = [Running(tmp_path, ["-m", "variant=A,B", f"seed={i}", *TINY, "interpret.enabled=false",
                                 f"hydra.sweep.dir=runs/sweeps/s{i}"]) for i in range(4)]
    for i, sw in enumerate(sweeps):
        assert sw.finish() == 0, (i, sw.output[-3000:])
        for error in ("database is locked", "duplicate column", "already exists"):
            assert error not in sw.output, (i, sw.output[-3000:])
    s = store(tmp_path)
    runs = s.client.search_runs([s.experiment_id], max_results=1000)
    parents = [r for r in runs if r.data.tags.get("ablate.role") == "sweep"]
    kids = [r for r in runs if r.data.tags.get("ablate.role") != "sweep"]
    unfinished = [(r.info.run_name, r.info.status, r.data.tags.get("ablate.error", "")[:300]) for r in runs
                  if r.info.status != "FINISHED"]
    assert len(parents) == 4 and len(kids) == 8 and not unfinished, (unfinished, [sw.output[-2000:] for sw in sweeps])
    db = sqlite3.connect(tmp_path / "runs" / "mlflow.db")
    assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert db.execute("select count(*) from (select 1 from metrics group by run_uuid, key, step, timestamp, value "
                      "having count(*) > 1)").fetchone()[0] == 0
    rows = dict(db.execute("select run_uuid, count(*) from metrics group by run_uuid").fetchall())
    for variant in ("A", "B"):  # the same config but the seed logs the same metrics at the same steps
        counts = {rows.get(r.info.run_id, 0) for r in kids if r.data.tags["ablate.variant"] == variant}
        assert len(counts) == 1 and counts.pop() > 0, (variant, rows)
