"""A full disk under a dataset build, on a real small filesystem (a tmpfs; skipped where this machine cannot mount
one): an error in one line, never a signal or a hang; no temporary folder left; the next build completes. A worker
that dies fails the build in one line; SIGTERM stops a build promptly."""

import multiprocessing as mp
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from ablate.data import SplitConfig, build, cache
from ablate.raster import RasterConfig
from ablate.world import WorldConfig
from helpers.process import Running
from helpers.train import TINY


@pytest.fixture
def small_disk(tmp_path):
    """A 4 MiB tmpfs: room for a few samples, not for 64."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if res.returncode:
        pytest.skip(f"cannot mount a tmpfs here ({res.stderr.strip() or 'mount failed'}): needs root")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def leftovers(root: Path) -> list[Path]:
    return list(root.rglob("*.tmp-*"))


def test_a_build_that_cannot_fit_is_refused_before_it_starts(small_disk):
    with pytest.raises(OSError, match=r"needs \d+ MiB under .*, \d+ MiB are free"):
        build(WorldConfig(), RasterConfig(), SplitConfig(0, 64), small_disk, workers=1, progress=False)
    assert not leftovers(small_disk)


@pytest.mark.parametrize("workers", [1, 2])
def test_running_out_of_space_mid_build_is_an_error_not_a_signal(small_disk, monkeypatch, workers):
    """The space check passed (another writer took the space after it): the blocks each file reserves up front run
    out, as ENOSPC; the half-built folder goes; a build that fits then completes."""
    monkeypatch.setattr(cache, "check_space", lambda *a: None)
    with pytest.raises(OSError, match=r"cannot write the dataset cache under .* \(No space left on device\)"):
        build(WorldConfig(), RasterConfig(), SplitConfig(0, 64), small_disk, workers=workers, progress=False)
    assert not leftovers(small_disk)
    monkeypatch.undo()
    folder = build(WorldConfig(), RasterConfig(), SplitConfig(0, 4), small_disk, workers=workers, progress=False)
    assert cache.check(folder, folder.name.split("-")[-1]) is None


@pytest.mark.slow
def test_a_worker_that_dies_fails_the_build_in_one_line(tmp_path):
    err: list[BaseException] = []

    def run():
        try:
            build(WorldConfig(), RasterConfig(), SplitConfig(0, 400), tmp_path, workers=2, progress=False)
        except BaseException as e:  # noqa: BLE001 - the test reads it
            err.append(e)

    t = threading.Thread(target=run)
    t.start()
    deadline = time.monotonic() + 60
    while not mp.active_children() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(2)
    os.kill(mp.active_children()[0].pid, signal.SIGKILL)
    t.join(120)
    assert not t.is_alive(), "the build hung after its worker died"
    assert len(err) == 1 and isinstance(err[0], OSError) and "a process building the dataset cache died" in str(err[0])
    assert not leftovers(tmp_path)


@pytest.mark.slow
def test_sigterm_stops_a_build_promptly_and_leaves_nothing_half_built(tmp_path):
    args = [f"data.root={tmp_path}/cache", f"tracking.root={tmp_path}/runs", f"hydra.run.dir={tmp_path}/run", *TINY,
            "data.train.n=3000", "data.workers=2"]
    job = Running(tmp_path, args)
    deadline = time.monotonic() + 120
    while not leftovers(tmp_path) and time.monotonic() < deadline and job.proc.poll() is None:
        time.sleep(0.05)  # the build's temporary folder: it is building
    assert leftovers(tmp_path), job.output[-2000:]
    time.sleep(3)
    t0 = time.monotonic()
    os.kill(job.proc.pid, signal.SIGTERM)
    rc = job.finish(60)
    assert rc == 130 and time.monotonic() - t0 < 30, job.output[-2000:]
    assert not leftovers(tmp_path / "cache")
    from helpers.train import store

    s = store(tmp_path)
    assert {r.info.status for r in s.client.search_runs([s.experiment_id], "")} == {"KILLED"}


@pytest.mark.slow
def test_a_sweep_whose_data_cannot_fit_stops_before_it_starts(small_disk, tmp_path):
    """The sweep's shared build (and every job's) would run out of space: one line, exit 2, no run at all."""
    from helpers.train import store, train

    res = train(tmp_path, "-m", "variant=A,B", *TINY, "data.train.n=64", "data.workers=2", f"data.root={small_disk}")
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 2 and last.startswith("ablate-train: error: the dataset cache") and "MiB are free" in last
    s = store(tmp_path)
    assert s.client.search_runs([s.experiment_id], "") == [] and not leftovers(small_disk)
