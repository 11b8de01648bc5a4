"""Dataset caches: hit, corrupt -> rebuilt, interrupted -> nothing half-written, parallel == serial."""

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import ablate.data.cache as cache
from ablate.data import DataConfig, SplitConfig, build, check
from ablate.data.dataset import DrivingDataset
from ablate.raster import CHANNELS

SPLIT = SplitConfig(seed_start=500, n=6)


def _arrays(folder):
    return {p.name: np.load(p) for p in sorted(folder.glob("*.npy"))}


STOPPED_MID_SEND = """
import multiprocessing as mp, sys, time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from helpers.process import half_a_chunk
from ablate.data.cache import stop_pool
pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
pool.submit(half_a_chunk, sys.argv[2])
while not Path(sys.argv[2]).exists():
    time.sleep(0.05)
time.sleep(0.5)  # the pool's manager thread is reading the message by now
stop_pool(pool)
print("stopped")
"""


def test_a_pool_stopped_while_a_worker_sends_its_chunk_stops_and_exits(tmp_path):
    """A build stopped early (a bad shard, an interrupt) kills its workers; one killed mid-send leaves half a
    message in the result pipe, which the pool's manager thread must not wait on for ever."""
    tests = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", STOPPED_MID_SEND, str(tests), str(tmp_path / "sent")], capture_output=True,
                       text=True, timeout=300)  # a stop that hangs fails here
    assert r.returncode == 0 and r.stdout.strip() == "stopped", r.stderr[-2000:]


def test_build_then_hit(tmp_path, world, raster, monkeypatch):
    folder = build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False)
    assert check(folder, folder.name.split("-", 1)[1], full=True) is None
    monkeypatch.setattr(cache, "_write", lambda *a, **k: pytest.fail("a cache hit must not rebuild"))
    assert build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False) == folder
    assert [p.name for p in tmp_path.iterdir()] == [folder.name]


def test_parallel_build_equals_serial(tmp_path, world, raster):
    a = build(world, raster, SPLIT, tmp_path / "a", "train", workers=1, progress=False)
    b = build(world, raster, SPLIT, tmp_path / "b", "train", workers=2, progress=False)
    aa, bb = _arrays(a), _arrays(b)
    assert aa.keys() == bb.keys() and all(np.array_equal(aa[k], bb[k]) for k in aa)
    assert (a / "meta.jsonl").read_text() == (b / "meta.jsonl").read_text()


@pytest.mark.parametrize("damage", ["flip", "truncate", "manifest", "missing"])
def test_damaged_cache_is_reported_and_rebuilt(tmp_path, world, raster, damage, caplog):
    folder = build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False)
    original = _arrays(folder)
    inputs = folder / "inputs.npy"
    if damage == "flip":
        with open(inputs, "r+b") as f:
            f.seek(os.path.getsize(inputs) // 2)
            byte = f.read(1)
            f.seek(-1, 1)
            f.write(bytes([byte[0] ^ 0xFF]))
    elif damage == "truncate":
        os.truncate(inputs, os.path.getsize(inputs) - 100)
    elif damage == "manifest":
        (folder / "manifest.json").write_text("{not json")
    else:
        (folder / "targets.npy").unlink()
    assert check(folder, folder.name.split("-", 1)[1]) is not None
    with caplog.at_level(logging.WARNING, logger="ablate.data"):
        again = build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False)
    assert again == folder
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "is damaged" in lines[0] and "rebuilding" in lines[0]
    rebuilt = _arrays(folder)
    assert all(np.array_equal(original[k], rebuilt[k]) for k in original)


def test_interrupted_build_leaves_no_half_cache(tmp_path, world, raster, monkeypatch):
    calls = []
    real = cache.sample_record

    def dies_after_three(seed, w, r, departures):
        calls.append(seed)
        if len(calls) > 3:
            raise KeyboardInterrupt
        return real(seed, w, r, departures)

    monkeypatch.setattr(cache, "sample_record", dies_after_three)
    with pytest.raises(KeyboardInterrupt):
        build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False)
    assert list(tmp_path.iterdir()) == []


KILLED_BUILD = """
import sys
from ablate.data import SplitConfig, build
from ablate.raster import RasterConfig
from ablate.world import WorldConfig
build(WorldConfig(), RasterConfig(), SplitConfig(0, 4000), sys.argv[1], "train", workers=1, progress=False)
"""


def test_killed_build_leaves_only_a_temporary_folder_that_the_next_build_clears(tmp_path, world, raster):
    proc = subprocess.Popen([sys.executable, "-c", KILLED_BUILD, str(tmp_path)])
    deadline = time.monotonic() + 60
    while not any(p.name.startswith(".train-") for p in tmp_path.glob(".*")) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = list(tmp_path.iterdir())
    assert left and all(p.name.startswith(".") and ".tmp-" in p.name for p in left)  # never a final-looking folder
    pid = int(left[0].name.rsplit("-", 2)[-2])
    assert pid == proc.pid
    cache._clean_stale(tmp_path, left[0].name[1:].split(".tmp-")[0])  # what the next build of that cache does first
    assert list(tmp_path.iterdir()) == []


def test_dataset_reads_the_cache(tmp_path, world, raster):
    folder = build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False)
    ds = DrivingDataset(folder)
    assert len(ds) == SPLIT.n
    s = ds[0]
    assert s["inputs"].shape == (17, raster.size_px, raster.size_px) and str(s["inputs"].dtype) == "torch.uint8"
    assert s["targets"].shape[0] == 22 and s["ego_future"].shape == (10, 4)
    assert int(s["seed"]) == SPLIT.seed_start
    assert len(ds.meta()) == SPLIT.n and ds.meta()[0]["causes"]
    with pytest.raises(IndexError):
        ds[SPLIT.n]


def test_past_dropout_is_seeded_and_blanks_the_past_only(tmp_path, world, raster):
    folder = build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False)
    plain, drop = DrivingDataset(folder), DrivingDataset(folder, past_dropout=1.0)
    ch = CHANNELS.index("ego_past")
    a, b = plain[1]["inputs"], drop[1]["inputs"]
    assert a[ch].any() and not b[ch].any()
    keep = [c for c in range(17) if c != ch]
    assert (a[keep] == b[keep]).all()
    half = DrivingDataset(folder, past_dropout=0.5, seed=3)
    first = [bool(half[i]["inputs"][ch].any()) for i in range(SPLIT.n)]
    assert first == [bool(half[i]["inputs"][ch].any()) for i in range(SPLIT.n)]
    half.set_epoch(1)
    assert any(first[i] != bool(half[i]["inputs"][ch].any()) for i in range(SPLIT.n))  # redrawn each epoch


def test_split_seed_ranges_must_be_disjoint():
    with pytest.raises(ValueError, match="overlap data.val seeds"):
        DataConfig(train=SplitConfig(0, 100), val=SplitConfig(50, 10))
    with pytest.raises(ValueError, match="data.test.n must be at least 1"):
        DataConfig(test=SplitConfig(2_000_000, 0))


def test_perturbed_starts_only_in_training(world):
    from ablate.data.cache import split_world

    data = DataConfig(perturb_train=0.5)
    assert split_world(world, data, "train").perturb.prob == 0.5
    assert split_world(world, data, "val").perturb.prob == 0.0 and split_world(world, data, "test").perturb.prob == 0.0


def test_departures_mine_the_episode_where_the_expert_sets_off(tmp_path, world, raster):
    """departures=1: every seed whose expert's episode sets off from rest is sampled there (its past at rest, its
    plan moving on), every other seed is its own sample at t = 0, byte for byte; and the cache is another one."""
    at_t0 = build(world, raster, SPLIT, tmp_path, "train", workers=1, progress=False)
    mined_split = SplitConfig(SPLIT.seed_start, SPLIT.n, departures=1.0)
    mined = build(world, raster, mined_split, tmp_path, "train", workers=1, progress=False)
    assert mined != at_t0
    times = [json.loads(line)["t_s"] for line in (mined / "meta.jsonl").read_text().splitlines()]
    a, b = _arrays(at_t0), _arrays(mined)
    moved = [i for i, t in enumerate(times) if t > 0]
    assert moved, "seeds 500-505 hold stop-sign and crosswalk departures"
    for i, t in enumerate(times):
        if t > 0:
            assert b["ego_past.npy"][i, :, 3].max() < cache.REST_MPS and b["ego_future.npy"][i, -1, 0] > cache.SET_OFF_M
        else:
            assert all(np.array_equal(a[k][i], b[k][i]) for k in a)


def test_departures_only_in_training():
    with pytest.raises(ValueError, match="data.val.departures=0.5: only training samples"):
        DataConfig(val=SplitConfig(1_000_000, 10, departures=0.5))
    with pytest.raises(ValueError, match=r"data.train.departures must lie in \[0, 1\]"):
        DataConfig(train=SplitConfig(0, 10, departures=1.5))
