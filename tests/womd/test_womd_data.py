"""`data=womd`: a synthetic shard built by the tests' own builder goes through the same cache as the world's splits
(hash split, lock, manifest, corrupt-cache check), `ablate-data build|show|verify`, and a smoke training whose
report reads n/a in every cause column; bad shards fail in one line and leave no cache."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ablate.config import load
from ablate.data.cache import check
from ablate.data.config import SAMPLE_KINDS, SPLITS
from ablate.data.sources import build_all
from ablate.womd.cache import position, share
from ablate.womd.tfrecord import write
from helpers.womd import scenario

N = 50


def _shard(path, n=N, first=0):
    write(path, [scenario(i, speed_mps=4.0 + 0.2 * (i % 20)).SerializeToString() for i in range(first, first + n)])
    return path


def _cfg(tmp_path, *more):
    return load(["data=womd", f"data.womd.path={tmp_path / 'shards'}", f"data.root={tmp_path / 'cache'}", "raster=smoke",
                 "data.workers=1", *more])


@pytest.fixture
def shards(tmp_path):
    (tmp_path / "shards").mkdir()
    _shard(tmp_path / "shards" / "synthetic.tfrecord-00000-of-00001")
    return tmp_path


def test_the_splits_share_out_the_scenarios_by_hash_and_keep_their_logged_futures(shards):
    cfg = _cfg(shards)
    paths = build_all(cfg.world, cfg.raster, cfg.data, progress=False)
    ids = {}
    for s, folder in paths.items():
        manifest = json.loads((folder / "manifest.json").read_text())
        meta = [json.loads(line) for line in (folder / "meta.jsonl").read_text().splitlines()]
        assert manifest["source"] == "womd" and manifest["causes_known"] is False and manifest["n"] == len(meta)
        ids[s] = {m["scenario_id"] for m in meta}
        lo, hi = share(cfg.data.womd, s)
        assert all(lo <= position(i) < hi for i in ids[s])
        kind = np.load(folder / "kind.npy")
        assert kind.shape == (len(meta),) and set(kind.tolist()) == {SAMPLE_KINDS.index("real")}
        assert not np.load(folder / "cause_kinds.npy").any()  # causes unknown, never made up
        assert len(np.unique(np.load(folder / "seed.npy"))) == len(meta)  # the pairing key: one per scenario
        fut = np.load(folder / "ego_future.npy", mmap_mode="r")
        assert np.all(np.diff(fut[:, :, 0], axis=1) > 0)  # every ego drives on along its logged track
    assert sum(map(len, ids.values())) == N and not (ids["train"] & ids["val"] or ids["train"] & ids["test"]
                                                      or ids["val"] & ids["test"])
    again = build_all(cfg.world, cfg.raster, cfg.data, progress=False)
    assert again == paths and all(check(p, p.name.split("-", 1)[1]) is None for p in paths.values())


def test_a_split_caps_at_n_and_a_split_with_shards_of_its_own_reads_them_whole(shards):
    _shard(shards / "own.tfrecord", n=7, first=100)
    cfg = _cfg(shards, "data.train.n=5", f"data.womd.test={shards / 'own.tfrecord'}")
    paths = build_all(cfg.world, cfg.raster, cfg.data, progress=False)
    n = {s: json.loads((p / "manifest.json").read_text())["n"] for s, p in paths.items()}
    assert n["train"] == 5 and n["test"] == 7
    meta = [json.loads(line) for line in (paths["test"] / "meta.jsonl").read_text().splitlines()]
    assert [m["scenario_id"] for m in meta] == [f"synthetic-{i:04d}" for i in range(100, 107)]


def test_new_shards_make_another_cache(shards):
    cfg = _cfg(shards)
    before = build_all(cfg.world, cfg.raster, cfg.data, progress=False, splits=("val",))["val"]
    _shard(shards / "shards" / "synthetic.tfrecord-00001-of-00002", n=5, first=N)
    after = build_all(cfg.world, cfg.raster, cfg.data, progress=False, splits=("val",))["val"]
    assert after != before


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "ablate.data.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)  # a build that hangs fails here, not at the suite's limit


@pytest.mark.slow  # the longest of the fast tier's tests: the fast tier stays under two minutes
def test_ablate_data_builds_shows_and_verifies_a_womd_split(shards):
    args = ["data=womd", f"data.womd.path={shards / 'shards'}", f"data.root={shards / 'cache'}", "raster=smoke",
            "data.workers=2", "--quiet"]
    built = cli("build", *args)
    assert built.returncode == 0, built.stderr
    assert [line.split(":")[0] for line in built.stdout.splitlines()] == list(SPLITS)
    shown = cli("show", *args, "--n", "2", "--out", str(shards / "p.png"))
    assert shown.returncode == 0 and (shards / "p.png").stat().st_size > 1000, shown.stderr
    ok = cli("verify", *args[:-1])
    assert ok.returncode == 0 and ok.stdout.count(" ok") == 3, ok.stdout + ok.stderr


def _not_a_scenario(b: bytes) -> bytes:
    from ablate.womd.tfrecord import masked_crc

    data = b"\x08\x01" * 40  # a valid protobuf that is no Scenario, in a valid record
    head = len(data).to_bytes(8, "little")
    return head + masked_crc(head).to_bytes(4, "little") + data + masked_crc(data).to_bytes(4, "little") + b


@pytest.mark.parametrize("damage, message", [
    (lambda b: b[:-3], "truncated record"),
    (lambda b: b[:5000] + bytes([b[5000] ^ 0xFF]) + b[5001:], "the record's CRC does not match"),
    (_not_a_scenario, "not a Scenario"),
])
def test_a_bad_shard_fails_in_one_line_naming_file_and_offset_and_keeps_no_cache(shards, damage, message):
    shard = shards / "shards" / "synthetic.tfrecord-00000-of-00001"
    shard.write_bytes(damage(shard.read_bytes()))
    r = cli("build", "data=womd", f"data.womd.path={shards / 'shards'}", f"data.root={shards / 'cache'}", "raster=smoke",
            "data.workers=2", "--quiet")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert message in r.stderr and str(shard) in r.stderr and "byte " in r.stderr
    root = shards / "cache" / "data"
    assert not [p for p in root.iterdir() if not p.name.startswith(".lock")] if root.exists() else True


@pytest.mark.parametrize("args, message", [
    (["data=womd"], "data=womd needs its shards: set data.womd.path="),
    (["data=womd", "data.womd.path=/nowhere/at/all"], "/nowhere/at/all: no such file or folder"),
    (["data=womd", "data.womd.path=/proc/self"], "no TFRecord shards"),
    (["data=womd", "data.womd.path=x", "data.recovery.rounds=1"], "a log has none: set data.recovery.rounds=0"),
    (["data=womd", "data.womd.path=x", "data.womd.val_share=0.6", "data.womd.test_share=0.5"], "must stay below 1"),
])
def test_bad_womd_settings_fail_in_one_line(tmp_path, args, message):
    r = cli("build", *args, f"data.root={tmp_path}", "--quiet")
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.mark.slow
def test_a_smoke_sweep_on_a_womd_shard_reports_its_cause_columns_as_n_a(shards):
    """The issue's path: 50 synthetic scenarios through `ablate-data build` and `ablate-train experiment=smoke
    data=womd` (A and F: the baseline and every component) to a report whose cause columns read n/a, the test split
    driven by log replay."""
    data = ["data=womd", f"data.womd.path={shards / 'shards'}", f"data.root={shards / 'cache'}"]
    built = cli("build", *data, "raster=smoke", "--quiet")
    assert built.returncode == 0, built.stderr
    r = subprocess.run([sys.executable, "-m", "ablate.train", "experiment=smoke", *data, "data.recovery.rounds=0", "variant=A,F",
                        f"tracking.root={shards / 'runs'}"], capture_output=True, text=True, cwd=shards)
    assert r.returncode == 0, r.stderr[-3000:]
    table = r.stdout[r.stdout.index("| configuration |"):]
    header = [c.strip() for c in table.splitlines()[0].strip("|").split("|")]
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip().strip("|").split("|")]
            for line in table.splitlines()[2:4]}
    assert set(rows) == {"A", "F"}
    lift, score = header.index("lift"), header.index("closed-loop score")
    assert rows["F"][lift] == "n/a" and rows["A"][lift] == "n/a"
    for v in "AF":  # what a log can have, it has: its closed loop is log replay
        assert rows[v][score] not in ("n/a", "–") and 0.0 <= float(rows[v][score].split()[0].strip("*")) <= 1.0
    assert rows["F"][header.index("S/log l")] not in ("n/a", "–")
    assert "n/a: the runs' scenes are logs" in r.stdout
    claims = {line.split("|")[2].strip(): line for line in r.stdout.splitlines() if line.startswith("| secondary |")}
    assert "| **n/a** | log data" in claims["F's attention lies on the cause more than B's (lift, causes other than "
                                           "the road)"]
    assert "n/a" not in claims["F drives no worse than A in closed loop (score, margin 0.05)"]
    from ablate.tracking import TrackingConfig, open_store

    store = open_store(TrackingConfig(root=str(shards / "runs")))
    kids = [r for r in store.client.search_runs([store.experiment_id]) if "ablate.variant" in r.data.tags]
    assert len(kids) == 2
    for r in kids:  # both closed loops drove (a failed pass would leave the run FINISHED with an error tag)
        assert not [k for k in r.data.tags if k.endswith("_error")], r.data.tags
        assert 0.0 <= r.data.metrics["val.closed_loop.score"] <= 1.0 and r.data.metrics["closed_loop.scenes"] > 0
        assert r.data.tags["ablate.data_source"] == "womd"


def test_ablate_drive_replays_a_log_s_test_split(shards):
    """`ablate-drive --policy cv data=womd ...`: the references drive the test split's first scenarios by log replay;
    what a log cannot judge reads nan."""
    r = subprocess.run([sys.executable, "-m", "ablate.drive.cli", "--policy", "cv", "--scenes", "3", "--horizon", "4",
                        "data=womd", f"data.womd.path={shards / 'shards'}", "raster=smoke",
                        f"tracking.root={shards / 'runs'}"], capture_output=True, text=True, cwd=shards)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {line.split("|")[1].strip(): line.split("|")[2:-1] for line in r.stdout.splitlines()
            if line.startswith(("| expert |", "| cv |"))}
    assert set(rows) == {"expert", "cv"} and all(int(v[0]) == 3 for v in rows.values())
    head = next(line for line in r.stdout.splitlines() if line.startswith("| policy |")).split("|")[2:-1]
    cols = [c.strip() for c in head]
    assert rows["expert"][cols.index("crosswalk_yield")].strip() == "nan"
    assert rows["expert"][cols.index("progress")].strip() == "1.000"  # the log is the expert
