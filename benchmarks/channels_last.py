"""Which op's backward pass fails under channels_last on this torch build? (a reproduction, not a benchmark)

Found with it on torch 2.13.0+cpu: the weight gradient of a 1x1 convolution with stride 2 and fewer than 16 input
channels (4, 8 and 12 crash; 16, 24 and 32 do not) on a channels_last input segfaults (or corrupts the heap:
"corrupted size vs. prev_size", SIGABRT), with one thread or two; the input gradient alone and stride 1 are fine.
The debug FeatureNet's first residual skip is such a convolution (8 -> 8, stride 2); `engine.fit` refuses
trainer.channels_last on a CPU for a model that has one (`channels_last_hazards`).

Every candidate op of the driver runs forward and backward on a channels_last input in its own subprocess,
`--tries` times (the failures were intermittent), and the exit status is reported: 0 ok, negative a signal
(-6 abort, -11 segfault), else a Python error. The whole driver is tried last.

    python benchmarks/channels_last.py [--tries 4] [--threads 2]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SETUP = """
import sys, torch
from torch import nn
from torch.nn import functional as F
torch.manual_seed(0)
torch.set_num_threads({threads})
torch.use_deterministic_algorithms({deterministic}, warn_only=True)  # as engine.seed_everything sets it
x = torch.randn(16, 32, 24, 24).contiguous(memory_format=torch.channels_last).requires_grad_()
"""
OPS = {
    "conv1x1": "m = nn.Conv2d(32, 32, 1).to(memory_format=torch.channels_last); y = m(x)",
    "conv1x1_stride2_cin8": ("x = torch.rand(8, 8, 96, 96).contiguous(memory_format=torch.channels_last); "
                             "m = nn.Conv2d(8, 8, 1, 2, bias=False).to(memory_format=torch.channels_last); y = m(x)"),
    "conv1x1_stride2_cin16": ("x = torch.rand(8, 16, 96, 96).contiguous(memory_format=torch.channels_last); "
                              "m = nn.Conv2d(16, 8, 1, 2, bias=False).to(memory_format=torch.channels_last); y = m(x)"),
    "conv3x3": "m = nn.Conv2d(32, 32, 3, padding=1).to(memory_format=torch.channels_last); y = m(x)",
    "conv3x3_stride2": "m = nn.Conv2d(32, 32, 3, 2, 1).to(memory_format=torch.channels_last); y = m(x)",
    "conv3x3_dilation4": "m = nn.Conv2d(32, 32, 3, padding=4, dilation=4).to(memory_format=torch.channels_last); y = m(x)",
    "conv3x3_no_bias": "m = nn.Conv2d(32, 32, 3, padding=1, bias=False).to(memory_format=torch.channels_last); y = m(x)",
    "group_norm": "m = nn.GroupNorm(4, 32); y = m(x)",
    "batch_norm": "m = nn.BatchNorm2d(32); y = m(x)",
    "adaptive_avg_pool": "y = F.adaptive_avg_pool2d(x, (12, 12))",
    "avg_pool": "y = F.avg_pool2d(x, 2)",
    "cat_channels": "y = torch.cat([x, x * 2], 1)",
    "spatial_softmax": "y = torch.softmax(x.flatten(2), -1)",
    "relu_inplace": "y = torch.relu_(x * 1.0)",
    "train_step_F": ("sys.path.insert(0, '.'); sys.path.insert(0, 'tests'); from ablate.config import load; "
                     "from ablate.models import build_model; from ablate.engine import train_step; "
                     "from ablate.recipe import LossWeights; from models.test_models import fake_batch; "
                     "a = load(['variant=F']); m = build_model(a.model, a.raster, a.world).to(memory_format=torch.channels_last); "
                     "o = torch.optim.Adam(m.parameters()); b = fake_batch(16); "
                     "[train_step(m, b, o, LossWeights(), s, channels_last=True) for s in range(3)]; y = x"),
    "driver_F": ("sys.path.insert(0, '.'); from ablate.config import load; from ablate.models import build_model; "
                 "a = load(['variant=F']); m = build_model(a.model, a.raster, a.world).to(memory_format=torch.channels_last); "
                 "inp = torch.rand(16, 17, 96, 96).contiguous(memory_format=torch.channels_last); "
                 "o = m(inp, torch.full((16,), 8.0)); y = o.waypoint_logits + o.offset.sum(2)"),
}


def run(op: str, threads: int, deterministic: bool) -> int:
    code = SETUP.format(threads=threads, deterministic=deterministic) + OPS[op] + "\ny.float().square().mean().backward()\n"
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, timeout=600).returncode


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tries", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ops", default=",".join(OPS))
    args = ap.parse_args()
    import torch

    print(f"torch {torch.__version__}, {args.threads} threads, {args.tries} tries per op (exit codes)")
    for op in args.ops.split(","):
        for det in (False, True):
            codes = [run(op, args.threads, det) for _ in range(args.tries)]
            print(f"{op:>20} deterministic={det!s:<5}: {'ok' if not any(codes) else 'FAILS'} {codes}", flush=True)


if __name__ == "__main__":
    main()
