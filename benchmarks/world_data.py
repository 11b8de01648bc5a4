"""Rasterization and dataset-build throughput (figures, not a timed test).

Rasterization: samples/s on one core for a busy scene (~36 lanes, ~34 agents x 5 frames), at 224^2 and
400^2 (80 m field of view), the fast path (static canvas warped per frame, batched transforms) next to a
naive baseline measured in the same run (every channel redrawn per frame, one cv2 call per element).
Build: end-to-end dataset build (simulate + render + write the cache) with 2 processes.

    python benchmarks/world_data.py [--frames-repeat 7] [--build-n 400]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).parent))
from busy import busy_scene  # noqa: E402

from ablate.data import SplitConfig, build  # noqa: E402
from ablate.raster import RasterConfig, Renderer  # noqa: E402
from ablate.world import WorldConfig  # noqa: E402


def rate(renderer: Renderer, frames: list[int], targets: bool, repeat: int) -> float:
    """Samples/s of the best of `repeat` passes over the frames, after one warm-up pass (as timeit does:
    the best pass is the one least disturbed by the rest of the machine)."""
    runs = []
    for _ in range(repeat + 1):
        t = time.perf_counter()
        for f in frames:
            renderer.render(f, targets=targets)
        runs.append(len(frames) / (time.perf_counter() - t))
    return max(runs[1:])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames-repeat", type=int, default=7)
    ap.add_argument("--build-n", type=int, default=400)
    args = ap.parse_args()
    cv2.setNumThreads(1)  # one core
    world = WorldConfig()
    scene = busy_scene(world)
    frames = list(scene.frames)
    print(f"busy scene: {len(scene.map.lanes)} lanes, {len(scene.agent_ids)} agents, {len(frames)} frames, one core")
    print(f"{'size':>5} {'what':>16} {'fast /s':>9} {'naive /s':>9} {'speed-up':>8}")
    for size in (224, 400):
        cfg = RasterConfig(size_px=size, m_per_px=80.0 / size)
        fast, naive = Renderer(scene, cfg, frames=frames), Renderer(scene, cfg, naive=True)
        t = time.perf_counter()
        Renderer(scene, cfg, frames=frames)
        canvas_ms = (time.perf_counter() - t) * 1e3
        for targets, what in ((False, "inputs (17 ch)"), (True, "inputs + targets")):
            f, n = rate(fast, frames, targets, args.frames_repeat), rate(naive, frames, targets, args.frames_repeat)
            print(f"{size:>5} {what:>16} {f:>9.0f} {n:>9.0f} {f / n:>7.1f}x")
        print(f"{size:>5} {'static canvas':>16} {canvas_ms:>8.1f} ms once per scene ({len(frames)} frames)")
    with tempfile.TemporaryDirectory() as tmp:
        raster = RasterConfig()
        for workers in (1, 2):
            t = time.perf_counter()
            build(world, raster, SplitConfig(0, args.build_n), Path(tmp) / str(workers), "bench", workers, progress=False)
            dt = time.perf_counter() - t
            print(f"dataset build, {args.build_n} samples at {raster.size_px}^2, {workers} process(es): "
                  f"{args.build_n / dt:.1f} samples/s ({dt:.1f} s)")


if __name__ == "__main__":
    main()
