"""Training as plain functions: the trainer's and optimiser's settings, one step, and fit (validation, a final test,
a checkpoint, resumable snapshots). Metrics go to a Tracker; nothing here imports MLflow. Evaluation is in
`ablate.evaluation`, batching in `ablate.data.batches`, checkpoint and snapshot files in `ablate.checkpoint`."""

from __future__ import annotations

import dataclasses
import logging
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, cast

import numpy as np
import torch

from ablate import losses
from ablate.checkpoint import load_snapshot, save_checkpoint, save_snapshot
from ablate.data.batches import Batches, shard
from ablate.evaluation import autocast, evaluate, prepare, speed, to_float
from ablate.models.driver import Driver
from ablate.recipe import LossWeights, OptimConfig, TrainerConfig

if TYPE_CHECKING:
    from ablate.drive.recovery import Recovery

log = logging.getLogger("ablate.engine")
PROGRESS_S = 30.0  # a progress line (step, loss, samples/s, ETA) this often while training


class Tracker(Protocol):
    def log_metrics(self, values: dict[str, float], step: int) -> None: ...


class MemoryTracker:
    """Keeps every logged value: for tests and for callers that log elsewhere afterwards."""

    def __init__(self) -> None:
        self.history: list[tuple[int, dict[str, float]]] = []

    def log_metrics(self, values: dict[str, float], step: int) -> None:
        self.history.append((step, dict(values)))


class NonFiniteLoss(FloatingPointError):
    pass


class Diverged(NonFiniteLoss):
    """The loss stayed far above where it started: the run learns nothing and must not be called FINISHED."""




def channels_last_hazards(model: torch.nn.Module) -> list[str]:
    """The convolutions whose weight gradient torch 2.13.0's CPU build crashes on under channels_last (SIGSEGV, or
    a corrupted heap): 1x1, stride > 1, fewer than 16 input channels (benchmarks/channels_last.py reproduces it)."""
    return [name for name, m in model.named_modules() if isinstance(m, torch.nn.Conv2d) and m.kernel_size == (1, 1)
            and max(m.stride) > 1 and m.in_channels < 16 and m.weight.requires_grad]


def compiled(model: torch.nn.Module) -> torch.nn.Module:
    """torch.compile of a model's training step. Inductor lays convolutions out channels_last by itself, which
    hits the CPU crash of `channels_last_hazards`: for such a model on a CPU that layout optimisation is off."""
    if channels_last_hazards(model) and next(model.parameters()).device.type == "cpu":
        import torch._inductor.config as inductor

        inductor.layout_optimization = False
    return torch.compile(model)


def hold_freed_memory() -> bool:
    """Have glibc's malloc keep freed blocks for reuse instead of returning them to the system. By default every
    activation above its (adaptive) mmap threshold is mapped fresh and faulted in page by page on each step, about
    30,000 page faults per training step of F at batch 16; held, a few hundred. `python benchmarks/settings.py`
    measures it (a few per cent of a CPU step, more for the smaller models). Peak memory is unchanged: the process
    keeps what it already used. False where the C library has no mallopt (not glibc)."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # malloc.h
    return all([mallopt(M_MMAP_THRESHOLD, 32 << 20),  # glibc's maximum: blocks below 32 MiB come from the heap
                mallopt(M_TRIM_THRESHOLD, 1 << 30), mallopt(M_TOP_PAD, 64 << 20)])


def torch_device(cfg: TrainerConfig) -> torch.device:
    """trainer.device as a torch device: `auto` is the GPU where torch sees one."""
    if cfg.device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if cfg.device == "cuda" and not torch.cuda.is_available():
        raise ValueError("trainer.device=cuda but torch sees no GPU; use trainer.device=cpu or auto")
    return torch.device(cfg.device)


def seed_everything(seed: int, threads: int) -> torch.Generator:
    """Seeds every generator and asks torch for its deterministic algorithms, without the NaN fill that mode
    also puts into every new uninitialised tensor (`torch.utils.deterministic.fill_uninitialized_memory`): a
    guard against ops that read memory before writing it, which costs 2,800 `fill_` calls per training step of
    F, about 6 % of the step on a CPU (11 % of A's; `python benchmarks/settings.py --setting fill`). The steps
    are bit-identical without it (tests/test_engine.py)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.utils.deterministic.fill_uninitialized_memory = False
    return torch.Generator().manual_seed(seed)


def train_step(model: Driver, batch: dict[str, torch.Tensor], opt: torch.optim.Optimizer, weights: LossWeights,
               step: int, grad_clip: float = 10.0, channels_last: bool = False, precision: str = "32") -> dict[str, float]:
    """One optimiser step. `model` may be wrapped in DistributedDataParallel (its gradients are then averaged)."""
    core = cast(Driver, getattr(model, "module", model))
    device = next(core.parameters()).device
    batch = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
    model.train()
    with autocast(device, precision):
        out = model(prepare(batch, channels_last), speed(batch))
    out = to_float(out)
    loss, terms = losses.total(out, losses.targets(batch, core.grid, core.steps, weights.waypoint_sigma), weights)
    if not torch.isfinite(loss):
        bad = ", ".join(f"{k}={v.item():.3g}" for k, v in terms.items() if not torch.isfinite(v)) or "the weighted sum"
        raise NonFiniteLoss(f"the loss became {loss.item()} at step {step} ({bad}); lower optim.lr or check the data")
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    opt.step()
    return {"loss": loss.item(), **{f"loss_{k}": v.item() for k, v in terms.items()}}


def fit(model: Driver, train_ds, val_ds, test_ds, cfg: TrainerConfig, optim: OptimConfig, weights: LossWeights,
        tracker: Tracker, dt: float, checkpoint: Path | None = None, snapshot: Path | None = None,
        samples: dict[str, np.ndarray] | None = None, maps: dict[str, np.ndarray] | None = None,
        bar: bool = False, on_eval: Callable[[Driver], dict[str, float]] | None = None,
        recovery: Recovery | None = None, draw: torch.Tensor | None = None) -> dict[str, float]:
    """Adam on optim.schedule; periodic validation; a final test; a checkpoint. bar: a progress bar on stderr
    (a single run at a terminal), besides the progress line every PROGRESS_S seconds. `on_eval(model)`, where
    given, adds metrics at every evaluation but the last (the validation split's closed loop; the caller drives the
    final weights). `recovery`, where given,
    collects its rounds of expert-labelled recovery data when their steps come and mixes them into the batches.
    `draw`, where given, weighs how often each training sample is drawn (`Batches`; data.decision_weight).
    Seed the model's construction too (`seed_everything` before `build_model`) for a repeatable run.

    `snapshot`: every cfg.snapshot_every steps the whole training state (weights, optimiser, schedule, data
    position, random state) is written there, and a fit that finds one resumes from it - a requeued job
    or an elastically restarted rank continues where the snapshot left off. `samples` and `maps`, when given,
    receive the test split's per-sample metrics and its attention maps and waypoints (`evaluate`). Under torch.distributed every
    rank trains on its share of each global batch; only rank 0 evaluates, logs, checkpoints and snapshots."""
    gen = seed_everything(cfg.seed, cfg.threads)
    dist = torch.distributed.is_available() and torch.distributed.is_initialized()
    rank, world = (torch.distributed.get_rank(), torch.distributed.get_world_size()) if dist else (0, 1)
    device = torch_device(cfg)
    if cfg.device == "auto" and device.type == "cpu" and cfg.precision != "32":
        log.warning("trainer.device=auto found no GPU: training on the CPU in fp32 (bf16 autocast is slower there)")
        cfg = dataclasses.replace(cfg, precision="32")
    if device.type == "cuda":
        device = torch.device("cuda", torch.cuda.current_device())  # this rank's GPU (set from LOCAL_RANK)
    else:
        hold_freed_memory()
    model = model.to(device)
    if cfg.channels_last and device.type == "cpu" and (hazards := channels_last_hazards(model)):
        log.warning("trainer.channels_last is off for this model: torch %s crashes on a CPU in the weight gradient of "
                    "a strided 1x1 convolution with fewer than 16 input channels (%s); it trains contiguous (make "
                    "model.feature_net.width >= 16 to have it)", torch.__version__, ", ".join(hazards))
        cfg = dataclasses.replace(cfg, channels_last=False)
    if cfg.channels_last:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=optim.lr, eps=optim.eps)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda step: optim.factor(step, cfg.steps))
    batches = Batches(train_ds, cfg.batch_size, gen, draw)
    # trainer.average_last: the mean of the weights (and buffers: BatchNorm's statistics) over the last steps
    average = torch.optim.swa_utils.AveragedModel(model, use_buffers=True) if cfg.average_last else None
    first = 1
    if snapshot is not None and Path(snapshot).exists():
        first = load_snapshot(Path(snapshot), model, opt, sched, batches, average) + 1
    wrapped = model
    if dist:
        wrapped = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    if cfg.compile:
        wrapped = compiled(wrapped)  # training steps only: evaluation runs the eager model
    evaluate_on = lambda ds, keep=None, kept_maps=None: evaluate(
        model, torch.utils.data.DataLoader(ds, batch_size=cfg.batch_size), weights, dt, cfg.channels_last,
        cfg.precision, keep, kept_maps)
    train_s = wait_s = 0.0  # the training steps' wall time, and the part of it spent waiting for batches
    first_loss, above = None, 0
    step = first - 1  # stays so when a snapshot of the last step left nothing to train
    said = time.perf_counter()
    from tqdm import tqdm

    progress = tqdm(total=cfg.steps, initial=first - 1, desc="training", unit="step", disable=not bar or rank != 0,
                    leave=False, dynamic_ncols=True)
    for step in range(first, cfg.steps + 1):
        if recovery is not None and (cost := recovery.before_step(model, step)) and rank == 0:
            tracker.log_metrics(cost, step)  # a round's drives and labels: not training time
        t0 = time.perf_counter()
        batch = next(batches)
        batch = shard(recovery.mix(batch, step) if recovery is not None else batch, rank, world)
        t1 = time.perf_counter()
        values = train_step(wrapped, batch, opt, weights, step, optim.grad_clip, cfg.channels_last, cfg.precision)
        sched.step()
        if average is not None and step > cfg.steps - cfg.average_last:
            average.update_parameters(model)
        wait_s, train_s = wait_s + t1 - t0, train_s + time.perf_counter() - t0
        first_loss = values["loss"] if first_loss is None else first_loss
        above = above + 1 if cfg.divergence and values["loss"] > cfg.divergence * first_loss else 0
        if above >= cfg.divergence_steps:
            raise Diverged(f"the loss diverged: {values['loss']:.3g} at step {step}, above {cfg.divergence:g} x its "
                           f"first value {first_loss:.3g} for {above} steps; lower optim.lr (now {optim.lr:g}) or "
                           "raise trainer.divergence")
        last = step == cfg.steps or bool(cfg.budget_s and train_s >= cfg.budget_s)  # the time budget spent
        if last and average is not None and int(average.n_averaged) > 0:  # validate, test, drive and save the average
            model.load_state_dict(average.module.state_dict())
        if rank == 0 and (time.perf_counter() - said >= PROGRESS_S or step == first):
            said, rate = time.perf_counter(), (step - first + 1) / train_s if train_s else 0.0
            log.info("step %d/%d: loss %.3f, %.1f samples/s, ETA %.1f min", step, cfg.steps, values["loss"],
                     rate * cfg.batch_size, (cfg.steps - step) / rate / 60 if rate else float("nan"))
        progress.update(1)
        progress.set_postfix(loss=f"{values['loss']:.3f}", refresh=False)
        if rank == 0:
            tracker.log_metrics({**{f"train/{k}": v for k, v in values.items()}, "train/lr": sched.get_last_lr()[0]}, step)
            if step % cfg.eval_every == 0 or last:
                tracker.log_metrics({f"val/{k}": v for k, v in evaluate_on(val_ds).items()}, step)
                if on_eval is not None and not last:  # more of the validation split (its closed loop); the final
                    # weights are the caller's to drive, once the checkpoint is safe (train.py)
                    tracker.log_metrics(on_eval(model), step)
                    model.train()
            if snapshot is not None and cfg.snapshot_every and step % cfg.snapshot_every == 0 and not last:
                save_snapshot(Path(snapshot), step, model, opt, sched, batches, average)
        if last:
            break
    progress.close()
    if first > cfg.steps and average is not None and int(average.n_averaged) > 0:  # resumed with nothing left to train
        model.load_state_dict(average.module.state_dict())
    steps_run = step - first + 1
    timing = {"time/train_s": train_s, "time/loader_wait_frac": wait_s / train_s if train_s else 0.0,
              "train/samples_per_s": steps_run * cfg.batch_size / train_s if train_s else 0.0, "train/steps": step}
    if rank == 0:
        t0 = time.perf_counter()
        log.info("test: evaluating %d samples", len(test_ds))
    final = {f"test/{k}": v for k, v in evaluate_on(test_ds, samples, maps).items()} if rank == 0 else {}
    if rank == 0:
        log.info("test: done in %.0f s: ADE %.3f m, FDE %.3f m", time.perf_counter() - t0, final.get("test/ade", float("nan")),
                 final.get("test/fde", float("nan")))
    final.update(timing if rank == 0 and steps_run > 0 else {})
    if rank == 0:
        tracker.log_metrics(final, step)
        if checkpoint is not None:
            save_checkpoint(model, checkpoint)
    if dist:
        torch.distributed.barrier()
    return final


