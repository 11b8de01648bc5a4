"""Training throughput and model FLOP/s per variant (figures, not a timed test).

Each variant trains a few steps (forward, all losses, backward, Adam) on random rasters; FLOPs are
counted with torch.utils.flop_counter; the fp32 matmul ceiling is measured in the same run.

    python benchmarks/models.py [--size cpu|paper|both] [--batch 16] [--steps 3]
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from ablate.losses import LossWeights, targets, total
from ablate.models import FEATURE_NETS, VARIANTS, ModelConfig, build_model, variant
from ablate.raster import RasterConfig
from ablate.world import WorldConfig


def matmul_ceiling(n: int = 2048, reps: int = 10) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t)


def batch(n: int, size: int) -> dict[str, torch.Tensor]:
    t = torch.zeros(n, 22, size, size, dtype=torch.uint8)
    t[:, 0] = 255
    fut = torch.zeros(n, 10, 4)
    fut[..., 0] = torch.arange(1, 11) * 1.5
    return {"inputs": torch.randint(0, 256, (n, 17, size, size), dtype=torch.uint8), "targets": t, "ego_future": fut}


def step(model, opt, b) -> None:
    out = model(b["inputs"])
    loss, _ = total(out, targets(b, model.grid, model.steps), LossWeights())
    opt.zero_grad()
    loss.backward()
    opt.step()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="both", choices=["cpu", "paper", "both"])
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--steps", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(2)
    torch.manual_seed(0)
    ceiling = matmul_ceiling()
    print(f"fp32 matmul ceiling: {ceiling / 1e9:.1f} GFLOP/s ({torch.get_num_threads()} threads)")
    sizes = {"cpu": (RasterConfig(), FEATURE_NETS["cpu"], args.batch),
             "paper": (RasterConfig(size_px=400, m_per_px=0.2), FEATURE_NETS["paper"], max(1, args.batch // 8))}
    world = WorldConfig()
    print(f"{'size':>6} {'var':>3} {'params':>9} {'batch':>5} {'samples/s':>9} {'GFLOP/sample':>12} {'GFLOP/s':>8} {'of ceiling':>10}")
    for name in (["cpu", "paper"] if args.size == "both" else [args.size]):
        raster, fn, n = sizes[name]
        b = batch(n, raster.size_px)
        for v in VARIANTS:
            model = build_model(variant(v, ModelConfig(feature_net=fn)), raster, world)
            opt = torch.optim.Adam(model.parameters(), lr=1e-4)
            step(model, opt, b)  # warm-up
            with FlopCounterMode(display=False) as fc:
                step(model, opt, b)
            flops = fc.get_total_flops()
            t = time.perf_counter()
            for _ in range(args.steps):
                step(model, opt, b)
            dt = (time.perf_counter() - t) / args.steps
            params = sum(p.numel() for p in model.parameters())
            print(f"{name:>6} {v:>3} {params:>9,} {n:>5} {n / dt:>9.1f} {flops / n / 1e9:>12.3f} {flops / dt / 1e9:>8.1f} "
                  f"{flops / dt / ceiling:>9.0%}")


if __name__ == "__main__":
    main()
