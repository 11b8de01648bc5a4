"""WOMD conversion on this machine: scenarios per second from a TFRecord shard to rendered samples (read, CRC
checks, decode, convert, render the inputs and targets), one process, on the tests' synthetic scenarios (the
dataset's licence keeps real ones out of the repository; a real scenario has more map features and agents).

    python benchmarks/womd.py [--scenarios 200]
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


if __name__ == "__main__":
    main()
