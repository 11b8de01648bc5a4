"""What holding freed memory in glibc's malloc (`ablate.engine.hold_freed_memory`, which `fit` calls on a CPU) buys
a CPU training step. One process per variant, one thread (a packed sweep job's setting), channels_last as
trainer=cpu trains: rounds of `--steps` steps alternate between glibc's defaults and the held setting, so that
both meet the same machine; the table prints the medians, their ratio and the page faults per step.

    python benchmarks/allocator.py [--variants A,F] [--rounds 4] [--steps 8] [--batch 16]
"""

from __future__ import annotations

import argparse
import ctypes
import resource
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # malloc.h
DEFAULT_THRESHOLD = 128 * 1024  # glibc's M_MMAP_THRESHOLD and M_TRIM_THRESHOLD before they adapt


def glibc_defaults() -> None:
    libc = ctypes.CDLL("libc.so.6")
    libc.mallopt(M_MMAP_THRESHOLD, DEFAULT_THRESHOLD)
    libc.mallopt(M_TRIM_THRESHOLD, DEFAULT_THRESHOLD)
    libc.mallopt(M_TOP_PAD, 0)
    libc.malloc_trim(0)


def measure(variant: str, rounds: int, steps: int, batch: int) -> dict[str, float]:
    import torch

    from ablate.engine import hold_freed_memory
    from models import batches, build, step

    torch.set_num_threads(1)
    model = build(variant, "cpu", batch).to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    data = batches(batch, model)
    data = [{**b, "inputs": b["inputs"].contiguous(memory_format=torch.channels_last)} for b in data]
    for b in data:  # warm-up
        step(model, opt, b)
    seconds: dict[bool, list[float]] = {False: [], True: []}
    faults: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(rounds):
        for held in (False, True):
            hold_freed_memory() if held else glibc_defaults()
            step(model, opt, data[0])  # the first step after a switch settles the heap
            f0, t0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, time.perf_counter()
            for i in range(steps):
                step(model, opt, data[i % len(data)])
            seconds[held].append((time.perf_counter() - t0) / steps)
            faults[held].append((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / steps)
    default, held_s = statistics.median(seconds[False]), statistics.median(seconds[True])
    return {"default_s": default, "held_s": held_s, "speedup": default / held_s,
            "faults_default": statistics.median(faults[False]), "faults_held": statistics.median(faults[True])}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variants", default="A,F")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--batch", type=int, default=16)
    a = ap.parse_args()
    if not sys.platform.startswith("linux"):
        sys.exit("benchmarks/allocator.py: glibc's mallopt is Linux-only; nothing to measure here")
    print("| variant | s/step, glibc defaults | s/step, freed memory held | speed-up | page faults/step (default → held) |\n"
          "|---|---|---|---|---|")
    for v in a.variants.split(","):
        r = measure(v, a.rounds, a.steps, a.batch)
        print(f"| {v} | {r['default_s']:.3f} | {r['held_s']:.3f} | {r['speedup']:.3f}× | "
              f"{r['faults_default']:,.0f} → {r['faults_held']:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
