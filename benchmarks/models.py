"""Training throughput per variant, and what surrounds the training step (figures, not a timed test).

One table, every figure measured in this run on this machine, ratios side by side:
- the baseline commit's own benchmark (`--baseline`, 0a856ab: its CPU default, stride 4, eager), run first;
- samples/s eager (trainer.threads threads, one job), channels_last (cl, the same job in that memory layout),
  compiled (torch.compile, warm cache), packed (cores one-thread jobs at once: their summed samples/s) and sweep
  (packed in channels_last: what the ablation sweep trains at); this tree eager at the baseline's stride 4;
- compile start-up: the first compiled step with an empty inductor cache (cold) and with the cache a
  previous process left (warm);
- GFLOP per sample (torch.utils.flop_counter) and GFLOP/s, eager and sweep, against the fp32 matmul ceiling;
- the engine's fit() (logging to a real sqlite store, snapshots on) against a bare loop over the same model
  and batches, per step in the steady state (a short and a long run of each, differenced, alternating rounds):
  overhead in %, and the share of each step spent waiting for the next batch (the data loader);
- a job's fixed cost: a fresh process importing ablate, opening the sweep's store, building the model and
  taking its first step, and exiting, each part timed; then the next job of the same process, as a launcher's
  worker runs it.

    python benchmarks/models.py [--variants A,F] [--steps 20] [--batch 16] [--no-compile] [--size cpu|paper]
                                [--baseline 0a856ab|none] [--overhead-steps 40] [--rounds 5] [--out docs/throughput.md]
    python benchmarks/models.py --profile A    # where one step of A spends its time (top ops)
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
from models import build, batches, in_channels_last, step
model, opt, data = build(args["variant"], args["size"], args["batch"], args["over"]), None, None
opt = torch.optim.Adam(model.parameters(), lr=1e-4)
data = batches(args["batch"], model)
if args["channels_last"]:
    model = in_channels_last(model, data)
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


def build(variant: str, size: str, batch: int, over: tuple[str, ...] = ()):
    import torch

    from ablate.config import load

    app = load([f"variant={variant}", *(["raster=paper", "model/feature_net=paper"] if size == "paper" else []), *over])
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


def in_channels_last(model, data: list[dict]):
    """The model and its batches' inputs in the channels_last layout (the batches in place), as trainer=cpu trains."""
    import torch

    for b in data:
        b["inputs"] = b["inputs"].contiguous(memory_format=torch.channels_last)
    return model.to(memory_format=torch.channels_last)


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
          channels_last: bool = False, over: tuple[str, ...] = ()) -> subprocess.Popen:
    env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache, "OMP_NUM_THREADS": str(threads)}
    args = json.dumps({"variant": variant, "size": size, "batch": batch, "steps": steps, "threads": threads,
                       "compile": compile_, "channels_last": channels_last, "over": list(over),
                       "bench": str(Path(__file__).parent)})
    return subprocess.Popen([sys.executable, "-c", CHILD, args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=ROOT)


def result(p: subprocess.Popen) -> dict:
    out, err = p.communicate()
    if p.returncode:
        raise RuntimeError(err[-2000:])
    return json.loads(out.strip().splitlines()[-1])


def matmul_ceiling(threads: int, n: int = 2048, reps: int = 10, rounds: int = 5) -> float:
    """fp32 GFLOP/s of a large matmul: the best of `rounds` rounds (a ceiling; a slow spell of a shared machine
    would otherwise lower it and flatter every share of it)."""
    import torch

    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = float("inf")
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(reps):
            a @ b
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 * reps / best


def flops_per_sample(variant: str, size: str, batch: int) -> float:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    model = build(variant, size, batch)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    b = batches(batch, model, 1)[0]
    with FlopCounterMode(display=False) as fc:
        step(model, opt, b)
    return fc.get_total_flops() / batch


def engine_overhead(variant: str, batch: int, steps: int, threads: int, rounds: int) -> tuple[float, list[float], float]:
    """fit()'s training loop against a bare loop over the same model and batches, in this process, per step in
    the steady state: each is timed over a short and a long run and the difference taken, so the first (cold)
    step and every other cost paid once cancel out. The two alternate for `rounds` rounds, and the median of the
    rounds' overheads is the figure (a round's two loops run side by side, so a slow spell of a shared machine
    hits both; it does not cancel between rounds). fit logs to a real sqlite MLflow store (RunTracker) and runs
    its snapshots; evaluation is left out (not part of the loop).
    -> (the median round's overhead, each round's overhead sorted, fit's median loader wait per step)."""
    import statistics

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

    def fitted(n: int, store, snapshot: Path) -> tuple[float, float]:
        run_id = store.client.create_run(store.experiment_id).info.run_id
        tracker = RunTracker(store, run_id, 200)
        cfg = TrainerConfig(steps=n, batch_size=batch, eval_every=10**6, threads=threads, snapshot_every=100)
        t = time.perf_counter()
        fit(build(variant, "cpu", batch), ds, ds, ds, cfg, OptimConfig(lr=1e-4), LossWeights(), tracker, 0.2,
            snapshot=snapshot)
        tracker.flush()
        return time.perf_counter() - t, tracker.store.client.get_run(run_id).data.metrics["time.loader_wait_frac"]

    evaluate = engine.evaluate
    engine.evaluate = lambda *a, **k: {}  # the training loop alone
    bare_d, fit_d, waits = [], [], []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            store = open_store(TrackingConfig(root=tmp))
            for r in range(rounds):
                bare_d.append(bare(long) - bare(short))
                fit_short, _ = fitted(short, store, Path(tmp) / f"short{r}.pt")
                fit_long, wait = fitted(long, store, Path(tmp) / f"long{r}.pt")
                fit_d.append(fit_long - fit_short)
                waits.append(wait)
    finally:
        engine.evaluate = evaluate
    each = sorted(f / b - 1 for f, b in zip(fit_d, bare_d))  # a round's two loops ran side by side
    return statistics.median(each), each, statistics.median(waits)


FIXED = r"""
import time; t = [time.time()]
import sys; sys.path.insert(0, 'benchmarks')
import torch, ablate.train; t.append(time.time())
torch.set_num_threads(1)
from ablate.tracking import TrackingConfig, open_store
from models import build, batches, step
for job in range(2):  # a fresh process's first job, then the next job of the same process (a launcher's worker)
    open_store(TrackingConfig(root=sys.argv[1])); t.append(time.time())
    m = build('A', 'cpu', 16); t.append(time.time())
    o = torch.optim.Adam(m.parameters()); step(m, o, batches(16, m, 1)[0]); t.append(time.time())
print(' '.join(map(repr, t)), flush=True)
"""


def fixed_cost(tmp: Path) -> dict[str, float]:
    """A job's fixed cost, by part: a fresh process imports ablate's job entry point, opens the sqlite store the
    sweep made (it exists: a first call here makes it), builds variant A and takes one training step; then it
    does the job's part again, as the next job of a launcher's worker does (joblib's workers run many jobs each,
    and pay the process's start, imports and exit once). Wall-clock stamps, the parent's and the child's."""
    subprocess.run([sys.executable, "-c", FIXED, str(tmp)], capture_output=True, text=True, cwd=ROOT, check=True)
    spawned = time.time()
    out = subprocess.run([sys.executable, "-c", FIXED, str(tmp)], capture_output=True, text=True, cwd=ROOT, check=True)
    ended = time.time()
    t = [float(x) for x in out.stdout.strip().splitlines()[-1].split()]
    d = [b - a for a, b in zip(t, t[1:])]
    return {"start": t[0] - spawned, "imports": d[0], "store": d[1], "model": d[2], "first step": d[3],
            "exit": ended - t[-1], "next store": d[4], "next model": d[5], "next first step": d[6]}


def baseline(rev: str, steps: int) -> dict[str, float]:
    """`rev`'s own benchmarks/models.py at its CPU default (eager, 2 threads, one process), run here and now
    from an export of its tree with this environment: {variant: samples/s}. It reads the table 0a856ab prints
    (rows `cpu <variant> <params> <batch> <samples/s> ...`)."""
    import io
    import tarfile

    got = subprocess.run(["git", "archive", rev], capture_output=True, cwd=ROOT)
    if got.returncode:
        sys.exit(f"benchmarks/models.py: error: commit {rev} is not in this clone ({got.stderr.decode().strip()}): "
                 "fetch it (a shallow clone lacks it) or pass --baseline none")
    tree = got.stdout
    with tempfile.TemporaryDirectory() as tmp:
        tarfile.open(fileobj=io.BytesIO(tree)).extractall(tmp, filter="data")
        out = subprocess.run([sys.executable, "benchmarks/models.py", "--size", "cpu", "--steps", str(steps)],
                             capture_output=True, text=True, cwd=tmp, env={**os.environ, "PYTHONPATH": tmp})
    if out.returncode:
        raise RuntimeError(f"{rev}'s benchmarks/models.py failed: {out.stderr[-2000:]}")
    rows = {r[1]: float(r[4]) for r in (line.split() for line in out.stdout.splitlines()) if r[:1] == ["cpu"]}
    if not rows:
        raise RuntimeError(f"{rev}'s benchmarks/models.py printed no `cpu` rows (--baseline reads 0a856ab's table)")
    return rows


def profile(variant: str, batch: int, steps: int = 5) -> list[str]:
    """Where a training step's CPU time goes, as the sweep trains it (one thread, channels_last): the share of
    convolutions (forward and backward), group norm and copies, then the top ops by self time."""
    import torch
    from torch.profiler import profile as torch_profile

    torch.set_num_threads(1)
    model = build(variant, "cpu", batch)
    data = batches(batch, model, 2)
    model = in_channels_last(model, data)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    for i in range(3):
        step(model, opt, data[i % 2])
    with torch_profile() as p:
        for i in range(steps):
            step(model, opt, data[i % 2])
    ops = sorted(p.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in ops)

    def share(*words: str) -> float:
        return sum(e.self_cpu_time_total for e in ops if any(w in e.key for w in words)) / total

    out = [f"{variant}, one thread, channels_last, {steps} steps of {batch}: {total / steps / 1e3:.0f} ms a step; "
           f"convolutions {share('convolution'):.0%}, group norm {share('group_norm'):.0%}, copies "
           f"{share('aten::copy_'):.0%}"]
    out += [f"  {e.key:<40} {e.self_cpu_time_total / total:>6.1%} {e.count // steps:>6} calls a step" for e in ops[:12]]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variants", default="A,B,C,D,E,F")
    ap.add_argument("--size", default="cpu", choices=["cpu", "paper"])
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2, help="threads of the one-job figures (the machine's cores)")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--baseline", default="0a856ab", help="the commit whose own benchmark runs first, for the "
                    "'x base' columns (its CPU default: stride 4); 'none' skips it")
    ap.add_argument("--overhead-steps", type=int, default=40, help="fit() against a bare loop: steps per round")
    ap.add_argument("--rounds", type=int, default=5, help="fit() against a bare loop: alternating rounds")
    ap.add_argument("--out", help="also write the figures, with the command that made them, to this Markdown file")
    ap.add_argument("--profile", metavar="VARIANT", help="only print where VARIANT's step spends its time")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    if args.profile:
        print("\n".join(profile(args.profile, args.batch)))
        return
    lines: list[str] = []

    def say(text: str) -> None:
        print(text, flush=True)
        lines.append(text)

    from ablate.sweep.launchers import cores

    jobs = cores()
    base = baseline(args.baseline, args.steps) if args.baseline != "none" and args.size == "cpu" else {}
    ceiling = matmul_ceiling(args.threads)
    say(f"fp32 matmul ceiling: {ceiling / 1e9:.1f} GFLOP/s ({args.threads} threads); packed: {jobs} jobs x 1 thread; "
        f"sweep: packed and channels_last, as hydra/launcher=local and trainer=cpu train the ablation")
    with tempfile.TemporaryDirectory() as tmp:
        f = fixed_cost(Path(tmp))
        fresh = f["start"] + f["imports"] + f["store"] + f["model"] + f["first step"] + f["exit"]
        reused = f["next store"] + f["next model"] + f["next first step"]
        per_worker = -(-18 // jobs)  # the ablation's 18 jobs on `jobs` workers
        say(f"fixed cost of a job in a fresh process: {fresh:.1f} s = start {f['start']:.1f} + imports "
            f"{f['imports']:.1f} + store {f['store']:.1f} + model {f['model']:.1f} + first step {f['first step']:.1f} "
            f"+ exit {f['exit']:.1f}")
        say(f"fixed cost of the next job in the same worker: {reused:.2f} s = store {f['next store']:.2f} + model "
            f"{f['next model']:.2f} + first step {f['next first step']:.2f}; the ablation's 18 jobs on {jobs} workers "
            f"({per_worker} each): {(fresh + (per_worker - 1) * reused) / per_worker:.2f} s a job")
        if args.size == "cpu":
            over, each, wait = engine_overhead("A", args.batch, args.overhead_steps, args.threads, args.rounds)
            say(f"engine fit() vs a bare loop, variant A, steady state ({args.rounds} alternating rounds of "
                f"{args.overhead_steps} steps, the median round): {over:+.1%} time per step (rounds: "
                f"{', '.join(f'{x:+.1%}' for x in each)}); loader wait {wait:.2%} of the step")
        say(f"{'var':>3} {'GFLOP/sample':>12} {'eager/s':>8} {'of ceil':>7} {'cl x':>5} {'compiled x':>10} "
            f"{'cold s':>7} {'warm s':>7} {'packed x':>8} {'sweep/s':>8} {'sweep x':>7} {'of ceil':>7}"
            + (f" {'base/s':>7} {'stride 4 x base':>15} {'eager x base':>12} {'sweep x base':>12}" if base else ""))
        for v in args.variants.split(","):
            flops = flops_per_sample(v, args.size, args.batch)

            def rate(threads: int, channels_last: bool = False, over: tuple[str, ...] = (), v: str = v) -> float:
                return result(child(v, args.size, args.batch, args.steps, threads, False, tmp, channels_last,
                                    over))["samples_per_s"]

            def packed(channels_last: bool, v: str = v) -> float:
                return sum(result(p)["samples_per_s"] for p in [
                    child(v, args.size, args.batch, args.steps, 1, False, tmp, channels_last) for _ in range(jobs)])

            eager = rate(args.threads)
            line = f"{v:>3} {flops / 1e9:>12.3f} {eager:>8.1f} {eager * flops / ceiling:>7.0%}"
            line += f" {rate(args.threads, True) / eager:>4.2f}x"
            if args.no_compile:
                line += f" {'-':>10} {'-':>7} {'-':>7}"
            else:
                cache = tempfile.mkdtemp(dir=tmp)
                cold = result(child(v, args.size, args.batch, args.steps, args.threads, True, cache))
                warm = result(child(v, args.size, args.batch, args.steps, args.threads, True, cache))
                line += f" {warm['samples_per_s'] / eager:>9.2f}x {cold['first_s']:>7.1f} {warm['first_s']:>7.1f}"
            sweep = packed(True)
            line += (f" {packed(False) / eager:>7.2f}x {sweep:>8.1f} {sweep / eager:>6.2f}x "
                     f"{sweep * flops / ceiling:>7.0%}")
            if base:
                line += (f" {base[v]:>7.1f} {rate(args.threads, over=('shape=stride_4',)) / base[v]:>14.2f}x "
                         f"{eager / base[v]:>11.2f}x {sweep / base[v]:>11.2f}x")
            say(line)
    if args.out:
        import datetime

        cmd = "python benchmarks/models.py " + " ".join(sys.argv[1:])
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text("\n".join([
            "# Training throughput", "", f"Generated by `{cmd}` on {datetime.date.today()} "
            f"({os.cpu_count()} cores, torch {__import__('torch').__version__}); samples/s of one training step "
            "(forward, every loss, backward, Adam) on random rasters.", "", "```", *lines, "```", "",
            *(KEY if base else KEY[:-1]), ""]))


KEY = [
    "Columns: `eager/s` one job of `--threads` threads; `of ceil` its GFLOP/s against the matmul ceiling; `cl x`, "
    "`compiled x` (warm inductor cache) and `packed x` (cores x one-thread jobs at once, summed) against eager; "
    "`cold s` / `warm s` the compiled first step with an empty and a warm cache; `sweep/s` packed in channels_last, "
    "what the ablation sweep trains at, and its share of the ceiling.",
    "`base/s` is the baseline commit's own benchmark at its CPU default (stride 4, eager, one job), run first in "
    "this invocation; `stride 4 x base` is this tree's eager job on that model shape (`shape=stride_4`; the losses "
    "and the ego-speed input have grown since), `eager x base` and `sweep x base` this tree at its default.",
]


if __name__ == "__main__":
    main()
