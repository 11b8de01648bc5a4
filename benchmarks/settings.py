"""What a process-wide setting of `fit` buys a CPU training step. One process per variant, one thread (a packed
sweep job's setting), channels_last as trainer=cpu trains, torch's deterministic algorithms on as `fit` runs:
rounds of `--steps` steps alternate between the setting off and on, so that both meet the same machine; the table
prints the medians, their ratio and the page faults per step.

- `--setting memory`: freed memory held by glibc's malloc (`engine.hold_freed_memory`) against glibc's defaults.
- `--setting fill`: deterministic mode without its NaN fill of every new tensor
  (`torch.utils.deterministic.fill_uninitialized_memory = False`, as `engine.seed_everything` sets it) against with.

The setting not measured stays as `fit` has it.

    python benchmarks/settings.py [--setting memory|fill] [--variants A,F] [--rounds 4] [--steps 8] [--batch 16]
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


def switch(setting: str, on: bool) -> None:
    import torch

    from ablate.engine import hold_freed_memory

    if setting == "memory":
        hold_freed_memory() if on else glibc_defaults()
    else:
        torch.utils.deterministic.fill_uninitialized_memory = not on


def measure(setting: str, variant: str, rounds: int, steps: int, batch: int) -> dict[str, float]:
    import torch
    from models import batches, build, step

    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True, warn_only=True)
    switch("memory", True)
    switch("fill", True)
    model = build(variant, "cpu", batch).to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    data = batches(batch, model)
    data = [{**b, "inputs": b["inputs"].contiguous(memory_format=torch.channels_last)} for b in data]
    for b in data:  # warm-up
        step(model, opt, b)
    seconds: dict[bool, list[float]] = {False: [], True: []}
    faults: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(rounds):
        for on in (False, True):
            switch(setting, on)
            step(model, opt, data[0])  # the first step after a switch settles the heap
            f0, t0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, time.perf_counter()
            for i in range(steps):
                step(model, opt, data[i % len(data)])
            seconds[on].append((time.perf_counter() - t0) / steps)
            faults[on].append((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / steps)
    off, on_s = statistics.median(seconds[False]), statistics.median(seconds[True])
    return {"off_s": off, "on_s": on_s, "speedup": off / on_s,
            "faults_off": statistics.median(faults[False]), "faults_on": statistics.median(faults[True])}


HEADERS = {"memory": ("glibc defaults", "freed memory held"),
           "fill": ("deterministic, NaN fill", "deterministic, no fill")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--setting", choices=sorted(HEADERS), default="memory")
    ap.add_argument("--variants", default="A,F")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--batch", type=int, default=16)
    a = ap.parse_args()
    if a.setting == "memory" and not sys.platform.startswith("linux"):
        sys.exit("benchmarks/settings.py: glibc's mallopt is Linux-only; nothing to measure here")
    off, on = HEADERS[a.setting]
    print(f"| variant | s/step, {off} | s/step, {on} | speed-up | page faults/step (off → on) |\n"
          "|---|---|---|---|---|")
    for v in a.variants.split(","):
        r = measure(a.setting, v, a.rounds, a.steps, a.batch)
        print(f"| {v} | {r['off_s']:.3f} | {r['on_s']:.3f} | {r['speedup']:.3f}× | "
              f"{r['faults_off']:,.0f} → {r['faults_on']:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
