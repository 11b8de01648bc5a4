"""Training throughput per variant, and what surrounds the training step (figures, not a timed test).

One table, every figure measured in this run on this machine, ratios side by side:
- samples/s eager (trainer.threads threads, one job), channels_last (cl, the same job in that memory layout),
  compiled (torch.compile, warm cache) and packed (cores // 1 jobs of one thread each, all at once: their summed
  samples/s);
- compile start-up: the first compiled step with an empty inductor cache (cold) and with the cache a
  previous process left (warm);
- GFLOP per sample (torch.utils.flop_counter) and GFLOP/s eager against the fp32 matmul ceiling;
- the engine's fit() (logging to a real sqlite store, snapshots on) against a bare loop over the same model
  and batches, per step in the steady state (a short and a long run of each, differenced): overhead in %, and
  the share of each step spent waiting for the next batch (the data loader);
- a job's fixed cost: a fresh process importing ablate, opening the sweep's store, building the model and
  taking its first step, each part timed.

    python benchmarks/models.py [--variants A,F] [--steps 20] [--batch 16] [--no-compile] [--size cpu|paper]
                                [--out docs/throughput.md]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = r"""
import json, os, sys, time
t_start = time.perf_counter()
args = json.loads(sys.argv[1])
import torch
torch.set_num_threads(args["threads"])
sys.path.insert(0, args["bench"])
from models import build, batches, step
model, opt, data = build(args["variant"], args["size"], args["batch"]), None, None
opt = torch.optim.Adam(model.parameters(), lr=1e-4)
data = batches(args["batch"], model)
if args["channels_last"]:
    model = model.to(memory_format=torch.channels_last)
    for b in data:
        b["inputs"] = b["inputs"].contiguous(memory_format=torch.channels_last)
fn = torch.compile(model) if args["compile"] else model
t0 = time.perf_counter()
step(fn, opt, data[0])
first = time.perf_counter() - t0
step(fn, opt, data[1])
t0 = time.perf_counter()
for i in range(args["steps"]):
    step(fn, opt, data[i % len(data)])
dt = time.perf_counter() - t0
print(json.dumps({"first_s": first, "samples_per_s": args["steps"] * args["batch"] / dt, "startup_s": t0 - t_start}))
"""


def build(variant: str, size: str, batch: int):
    import torch

    from ablate.config import load

    over = [f"variant={variant}"] + (["raster=paper", "model/feature_net=paper"] if size == "paper" else [])
    app = load(over)
    torch.manual_seed(0)
    from ablate.models import build_model

    return build_model(app.model, app.raster, app.world)


def batches(n: int, model, count: int = 4) -> list[dict]:
    import torch

    size = model.grid.size_px
    g = torch.Generator().manual_seed(0)
    out = []
    for _ in range(count):
        t = torch.zeros(n, 22, size, size, dtype=torch.uint8)
        t[:, 0] = 255
        fut = torch.zeros(n, 10, 4)
        fut[..., 0] = torch.arange(1, 11) * 1.5 + torch.rand(n, 1, generator=g)
        fut[..., 3] = 7.5
        past = torch.zeros(n, 5, 4)
        past[..., 3] = 7.5
        out.append({"inputs": torch.randint(0, 256, (n, 17, size, size), dtype=torch.uint8, generator=g), "targets": t,
                    "ego_future": fut, "ego_past": past})
    return out


def step(model, opt, b) -> None:
    from ablate.losses import targets, total
    from ablate.recipe import LossWeights

    core = getattr(model, "_orig_mod", model)
    out = model(b["inputs"], b["ego_past"][:, -1, 3])
    loss, _ = total(out, targets(b, core.grid, core.steps), LossWeights())
    opt.zero_grad()
    loss.backward()
    opt.step()


def child(variant: str, size: str, batch: int, steps: int, threads: int, compile_: bool, cache: str,
          channels_last: bool = False) -> subprocess.Popen:
    env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache, "OMP_NUM_THREADS": str(threads)}
    args = json.dumps({"variant": variant, "size": size, "batch": batch, "steps": steps, "threads": threads,
                       "compile": compile_, "channels_last": channels_last, "bench": str(Path(__file__).parent)})
    return subprocess.Popen([sys.executable, "-c", CHILD, args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=ROOT)


def result(p: subprocess.Popen) -> dict:
    out, err = p.communicate()
    if p.returncode:
        raise RuntimeError(err[-2000:])
    return json.loads(out.strip().splitlines()[-1])


def matmul_ceiling(threads: int, n: int = 2048, reps: int = 10) -> float:
    import torch

    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t)


def flops_per_sample(variant: str, size: str, batch: int) -> float:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    model = build(variant, size, batch)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    b = batches(batch, model, 1)[0]
    with FlopCounterMode(display=False) as fc:
        step(model, opt, b)
    return fc.get_total_flops() / batch


def engine_overhead(variant: str, batch: int, steps: int, threads: int) -> tuple[float, float]:
    """fit()'s training loop against a bare loop over the same model and batches, in this process, per step in
    the steady state: each is timed over a short and a long run and the difference taken, so the first (cold)
    step and every other cost paid once cancel out. fit logs to a real sqlite MLflow store (RunTracker) and
    runs its snapshots; evaluation is left out (not part of the loop). Also fit's loader wait per step."""
    import torch

    from ablate import engine
    from ablate.engine import fit
    from ablate.recipe import LossWeights, OptimConfig, TrainerConfig
    from ablate.tracking import RunTracker, TrackingConfig, open_store

    torch.set_num_threads(threads)
    model = build(variant, "cpu", batch)
    data = batches(batch, model, 8)
    ds = [{k: v[i] for k, v in b.items()} | {"kind": torch.tensor(0, dtype=torch.int8),
                                             "cause_kinds": torch.zeros(7, dtype=torch.uint8)}
          for b in data for i in range(batch)]
    short, long = 5, 5 + steps

    def bare(n: int) -> float:
        torch.manual_seed(0)
        t = time.perf_counter()
        m = build(variant, "cpu", batch)
        opt = torch.optim.Adam(m.parameters(), lr=1e-4)
        for i in range(n):
            step(m, opt, data[i % len(data)])
        return time.perf_counter() - t

    def fitted(n: int, store, run_id: str, folder: Path) -> tuple[float, float]:
        tracker = RunTracker(store, run_id, 200)
        cfg = TrainerConfig(steps=n, batch_size=batch, eval_every=10**6, threads=threads, snapshot_every=100)
        t = time.perf_counter()
        fit(build(variant, "cpu", batch), ds, ds, ds, cfg, OptimConfig(lr=1e-4), LossWeights(), tracker, 0.2,
            snapshot=folder / f"snap{n}.pt")
        tracker.flush()
        return time.perf_counter() - t, tracker.store.client.get_run(run_id).data.metrics["time.loader_wait_frac"]

    evaluate = engine.evaluate
    engine.evaluate = lambda *a, **k: {}  # the training loop alone
    try:
        with tempfile.TemporaryDirectory() as tmp:
            store = open_store(TrackingConfig(root=tmp))
            runs = [store.client.create_run(store.experiment_id).info.run_id for _ in range(2)]
            bare_s = [bare(long) - bare(short), bare(long) - bare(short)]
            fit_short, _ = fitted(short, store, runs[0], Path(tmp))
            fit_long, wait = fitted(long, store, runs[1], Path(tmp))
    finally:
        engine.evaluate = evaluate
    return (fit_long - fit_short) / min(bare_s) - 1, wait


FIXED = r"""
import time; t = [time.perf_counter()]
import sys; sys.path.insert(0, 'benchmarks')
import torch, ablate.train; t.append(time.perf_counter())
torch.set_num_threads(1)
from ablate.tracking import TrackingConfig, open_store
open_store(TrackingConfig(root=sys.argv[1])); t.append(time.perf_counter())
from models import build, batches, step
m = build('A', 'cpu', 16); t.append(time.perf_counter())
o = torch.optim.Adam(m.parameters()); step(m, o, batches(16, m, 1)[0]); t.append(time.perf_counter())
print(' '.join(str(b - a) for a, b in zip(t, t[1:])))
"""


def fixed_cost(tmp: Path) -> tuple[float, list[float]]:
    """A fresh process as a sweep's job starts: import ablate's job entry point, open the sqlite store the sweep
    made (it exists: a first call here makes it), build variant A, one training step. -> (wall time with the
    interpreter's start-up, [imports, store, model, first step])."""
    subprocess.run([sys.executable, "-c", FIXED, str(tmp)], capture_output=True, text=True, cwd=ROOT, check=True)
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", FIXED, str(tmp)], capture_output=True, text=True, cwd=ROOT, check=True)
    return time.perf_counter() - t, [float(x) for x in out.stdout.strip().splitlines()[-1].split()]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variants", default="A,B,C,D,E,F")
    ap.add_argument("--size", default="cpu", choices=["cpu", "paper"])
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2, help="threads of the one-job figures (the machine's cores)")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--out", help="also write the figures, with the command that made them, to this Markdown file")
    args = ap.parse_args()
    lines: list[str] = []

    def say(text: str) -> None:
        print(text, flush=True)
        lines.append(text)

    sys.path.insert(0, str(ROOT))
    from ablate.sweep.launchers import cores

    jobs = cores()
    ceiling = matmul_ceiling(args.threads)
    say(f"fp32 matmul ceiling: {ceiling / 1e9:.1f} GFLOP/s ({args.threads} threads); packed: {jobs} jobs x 1 thread")
    with tempfile.TemporaryDirectory() as tmp:
        fixed, parts = fixed_cost(Path(tmp))
        say(f"fixed cost of a job (fresh process, the sweep's store already made): {fixed:.1f} s = imports "
            f"{parts[0]:.1f} + store {parts[1]:.1f} + model {parts[2]:.1f} + first step {parts[3]:.1f} + interpreter "
            f"{fixed - sum(parts):.1f}")
        if args.size == "cpu":
            over, wait = engine_overhead("A", args.batch, args.steps, args.threads)
            say(f"engine fit() vs a bare loop, variant A, steady state ({args.steps} steps): {over:+.1%} time per step; "
                f"loader wait {wait:.2%} of the step")
        say(f"{'var':>3} {'GFLOP/sample':>12} {'eager/s':>8} {'GFLOP/s':>8} {'of ceil':>7} {'packed/s':>8} "
              f"{'packed x':>8} {'cl/s':>6} {'cl x':>5} {'compiled/s':>10} {'compiled x':>10} {'cold s':>7} {'warm s':>7}")
        for v in args.variants.split(","):
            flops = flops_per_sample(v, args.size, args.batch)
            eager = result(child(v, args.size, args.batch, args.steps, args.threads, False, tmp))["samples_per_s"]
            packed = sum(result(p)["samples_per_s"] for p in
                         [child(v, args.size, args.batch, args.steps, 1, False, tmp) for _ in range(jobs)])
            line = (f"{v:>3} {flops / 1e9:>12.3f} {eager:>8.1f} {eager * flops / 1e9:>8.1f} {eager * flops / ceiling:>7.0%} "
                    f"{packed:>8.1f} {packed / eager:>7.2f}x")
            cl = result(child(v, args.size, args.batch, args.steps, args.threads, False, tmp, True))["samples_per_s"]
            line += f" {cl:>6.1f} {cl / eager:>4.2f}x"
            if not args.no_compile:
                cache = tempfile.mkdtemp(dir=tmp)
                cold = result(child(v, args.size, args.batch, args.steps, args.threads, True, cache))
                warm = result(child(v, args.size, args.batch, args.steps, args.threads, True, cache))
                line += (f" {warm['samples_per_s']:>10.1f} {warm['samples_per_s'] / eager:>9.2f}x "
                         f"{cold['first_s']:>7.1f} {warm['first_s']:>7.1f}")
            say(line)
    if args.out:
        import datetime

        cmd = "python benchmarks/models.py " + " ".join(sys.argv[1:])
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text("\n".join([
            "# Training throughput", "", f"Generated by `{cmd}` on {datetime.date.today()} "
            f"({os.cpu_count()} cores, torch {__import__('torch').__version__}); samples/s of one training step "
            "(forward, every loss, backward, Adam) on random rasters.", "", "```", *lines, "```", ""]))


if __name__ == "__main__":
    main()
