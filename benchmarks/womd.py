"""WOMD conversion on this machine: scenarios per second from a TFRecord shard to rendered samples (read, CRC
checks, decode, convert, render the inputs and targets), one process, on the tests' synthetic scenarios (the
dataset's licence keeps real ones out of the repository; a real scenario has more map features and agents); then
the whole `data=womd` cache build (the same, plus writing the arrays and checksumming them) over 1 and over
`--workers` processes, and the ratio.

    python benchmarks/womd.py [--scenarios 200] [--workers 2]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--scenarios", type=int, default=200)
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()

    from ablate.raster import RasterConfig
    from ablate.raster.render import Renderer
    from ablate.womd.convert import Counts, to_scene
    from ablate.womd.reader import scenarios
    from ablate.womd.tfrecord import write
    from ablate.world import WorldConfig
    from helpers.womd import shard_bytes

    world, raster = WorldConfig(), RasterConfig()
    with tempfile.TemporaryDirectory() as tmp:
        shard = Path(tmp) / "synthetic.tfrecord-00000-of-00001"
        write(shard, shard_bytes(a.scenarios))
        size = shard.stat().st_size
        counts, stages = Counts(), {"read and decode": 0.0, "convert": 0.0, "render": 0.0}
        t0 = time.perf_counter()
        it = iter(scenarios(shard))
        done = 0
        while True:
            t = time.perf_counter()
            try:
                _, _, s = next(it)
            except StopIteration:
                break
            t1 = time.perf_counter()
            sc = to_scene(s, world, counts)
            t2 = time.perf_counter()
            Renderer(sc, raster).render()
            t3 = time.perf_counter()
            for k, dt in zip(stages, (t1 - t, t2 - t1, t3 - t2)):
                stages[k] += dt
            done += 1
        total = time.perf_counter() - t0
        print(f"{done} synthetic scenarios ({size / done / 1024:.0f} KiB each), one process: "
              f"{done / total:.1f} scenarios/s (" + ", ".join(f"{k} {v / total:.0%}" for k, v in stages.items()) + ")")
        rates = {w: _cache_build(shard, Path(tmp) / f"cache-{w}", a.scenarios, w) for w in sorted({1, a.workers})}
    for w, r in rates.items():
        print(f"the data=womd cache build (raster=default, every scenario to the train split), {w} process(es): "
              f"{r:.1f} scenarios/s" + (f", {r / rates[1]:.2f}x one process's" if w != 1 else ""))


def _cache_build(shard: Path, root: Path, n: int, workers: int) -> float:
    from ablate.config import load
    from ablate.data.sources import build_split

    cfg = load(["data=womd", f"data.womd.path={shard}", f"data.root={root}", "data.womd.val_share=0",
                "data.womd.test_share=0", f"data.train.n={n}", f"data.workers={workers}"])
    t0 = time.perf_counter()
    build_split(cfg.world, cfg.raster, cfg.data, "train", progress=False)
    return n / (time.perf_counter() - t0)


if __name__ == "__main__":
    main()
