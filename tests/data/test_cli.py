"""`ablate-data` end to end: build, hit, show (a PNG people can look at), verify, bad input."""

import subprocess
import sys

import pytest

SMALL = ["data.train.n=6", "data.val.n=2", "data.test.n=2", "data.workers=2"]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "ablate.data.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.slow
def test_build_show_verify(tmp_path):
    root = f"data.root={tmp_path}"
    first = run("build", root, *SMALL, "--quiet")
    assert first.returncode == 0, first.stderr
    assert [l.split(":")[0] for l in first.stdout.splitlines()] == ["train", "val", "test"]
    built = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    again = run("build", root, *SMALL, "--quiet")
    assert again.returncode == 0, again.stderr
    assert {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in tmp_path.iterdir()} == built  # a hit: nothing rebuilt
    out = tmp_path / "preview.png"
    shown = run("show", root, *SMALL, "--n", "3", "--out", str(out), "--quiet")
    assert shown.returncode == 0, shown.stderr
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.shape[0] > 200 and img.shape[1] > 1000 and img[..., :3].std() > 0.05  # not blank
    ok = run("verify", root, *SMALL)
    assert ok.returncode == 0 and ok.stdout.count(" ok") == 3


@pytest.mark.parametrize("args, message", [
    (["world=moon"], "Could not find 'world/moon'; available options: default"),
    (["raster.sizepx=10"], "raster.sizepx: Key 'sizepx' not in 'RasterConfig'; did you mean 'size_px'?"),
    (["raster.size_px=big"], "raster.size_px: Value 'big' of type 'str' could not be converted to Integer"),
    (["raster.size_px=0"], "raster.size_px must be a positive number of pixels"),
    (["raster.size_px=32"], "cannot hold the 2.0 s horizon"),
    (["world.kinds=[cruise,roundabout]"], "unknown scenario kind 'roundabout'"),
    (["data.val.seed_start=10"], "overlap data.val seeds"),
    (["data.root=/proc/ablate"], "cannot write the dataset cache under /proc/ablate"),
    (["--split", "holdout"], "unknown split 'holdout'"),
])
@pytest.mark.slow
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    res = run("build", *args, "--quiet", cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert not list(tmp_path.iterdir())  # nothing written
