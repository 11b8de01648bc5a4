"""Training as plain functions: the trainer's and optimiser's settings, one step, and fit (validation, a final test,
a checkpoint, resumable snapshots). Metrics go to a Tracker; nothing here imports MLflow. Evaluation is in
`ablate.evaluation`, batching in `ablate.data.batches`, checkpoint and snapshot files in `ablate.checkpoint`."""

from __future__ import annotations

import dataclasses
import logging
import math
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, cast

import numpy as np
import torch

from ablate import losses
from ablate.checkpoint import load_snapshot, save_checkpoint, save_snapshot
from ablate.data.batches import Batches, shard
from ablate.evaluation import autocast, evaluate, prepare, speed, to_float
from ablate.losses import LossWeights
from ablate.models.driver import Driver

log = logging.getLogger("ablate.engine")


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


@dataclass
class TrainerConfig:
    steps: int = 300
    batch_size: int = 16
    eval_every: int = 100
    threads: int = 2
    seed: int = 0
    # the channels_last memory layout (~1.2x on a CPU); on a CPU a model with a convolution torch 2.13.0 crashes
    # on under it (`channels_last_hazards`) trains contiguous, with a warning
    channels_last: bool = False
    # torch.compile of the training forward and backward (inductor); its cache persists under
    # <data.root>/inductor, so a model shape is compiled once, not once per job
    compile: bool = False
    # the run fails as diverged when the loss stays above this multiple of its first value for
    # `divergence_steps` consecutive steps (0: never)
    divergence: float = 100.0
    divergence_steps: int = 20
    device: str = "cpu"  # cpu | cuda | auto (cuda when there is one)
    precision: str = "32"  # 32 | bf16 (autocast, GPU only: on a CPU bf16 ran five times slower than fp32)
    snapshot_every: int = 100  # steps between resumable snapshots in the job's folder (0: none)
    devices: int = 1  # processes per node for DDP, launched with torchrun --nproc_per_node
    nodes: int = 1

    def __post_init__(self) -> None:
        for k in ("steps", "batch_size", "eval_every", "threads", "devices", "nodes"):
            if getattr(self, k) < 1:
                raise ValueError(f"trainer.{k} must be >= 1, got {getattr(self, k)}")
        if self.divergence < 0 or self.divergence_steps < 1:
            raise ValueError("trainer.divergence must be >= 0 (0: off) and trainer.divergence_steps >= 1")
        if self.snapshot_every < 0:
            raise ValueError(f"trainer.snapshot_every must be >= 0 (0: no snapshots), got {self.snapshot_every}")
        if self.device not in ("cpu", "cuda", "auto"):
            raise ValueError(f"trainer.device must be cpu, cuda or auto, got {self.device!r}")
        if self.precision not in ("32", "bf16"):
            raise ValueError(f"trainer.precision must be 32 or bf16, got {self.precision!r}")
        if self.precision == "bf16" and self.device == "cpu":
            raise ValueError("trainer.precision=bf16 is for GPUs (trainer.device=cuda); on a CPU bf16 autocast is "
                             "about five times slower than fp32: use trainer.precision=32")
        if self.batch_size % self.world_size:
            raise ValueError(f"trainer.batch_size {self.batch_size} must split evenly over trainer.devices x "
                             f"trainer.nodes = {self.world_size} processes")

    @property
    def world_size(self) -> int:
        return self.devices * self.nodes

    def torch_device(self) -> torch.device:
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        if self.device == "cuda" and not torch.cuda.is_available():
            raise ValueError("trainer.device=cuda but torch sees no GPU; use trainer.device=cpu or auto")
        return torch.device(self.device)


@dataclass
class OptimConfig:
    """Adam with an exponentially decaying learning rate (the paper's training), or a cosine decay to zero at
    trainer.steps (lever `cosine`; at the `ablation` budget it trained worse: README, Results)."""

    lr: float = 1e-3
    schedule: str = "exp"  # exp: times lr_decay every lr_decay_steps | cosine: half a cosine to 0 at trainer.steps
    lr_decay: float = 0.5  # the learning rate is multiplied by this every lr_decay_steps (exponentially)
    lr_decay_steps: int = 1000
    grad_clip: float = 10.0
    eps: float = 1e-8  # Adam's epsilon
    warmup_steps: int = 0  # linear warm-up of the learning rate from lr / warmup_steps (0: none)

    def __post_init__(self) -> None:
        if not self.eps > 0:
            raise ValueError(f"optim.eps must be > 0, got {self.eps}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"optim.lr must be a positive number, got {self.lr}")
        if not 0 < self.lr_decay <= 1:
            raise ValueError(f"optim.lr_decay must lie in (0, 1], got {self.lr_decay}")
        if self.lr_decay_steps < 1 or self.grad_clip <= 0:
            raise ValueError("optim.lr_decay_steps must be >= 1 and optim.grad_clip > 0")
        if self.warmup_steps < 0:
            raise ValueError(f"optim.warmup_steps must be >= 0, got {self.warmup_steps}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"optim.schedule: unknown option {self.schedule!r}; valid: {', '.join(SCHEDULES)}")

    def factor(self, step: int, total: int) -> float:
        """The learning rate's multiplier after `step` of `total` optimiser steps: warm-up, then the decay."""
        warm = min(1.0, (step + 1) / self.warmup_steps) if self.warmup_steps else 1.0
        if self.schedule == "cosine":
            return warm * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / total))
        return warm * self.lr_decay ** (step / self.lr_decay_steps)


SCHEDULES = ("exp", "cosine")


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


def seed_everything(seed: int, threads: int) -> torch.Generator:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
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
        samples: dict[str, np.ndarray] | None = None) -> dict[str, float]:
    """Adam on optim.schedule; periodic validation; a final test; a checkpoint.
    Seed the model's construction too (`seed_everything` before `build_model`) for a repeatable run.

    `snapshot`: every cfg.snapshot_every steps the whole training state (weights, optimiser, schedule, data
    position, random state) is written there, and a fit that finds one resumes from it - a requeued job
    or an elastically restarted rank continues where the snapshot left off. `samples`, when given, receives
    the test split's per-sample metrics. Under torch.distributed every
    rank trains on its share of each global batch; only rank 0 evaluates, logs, checkpoints and snapshots."""
    gen = seed_everything(cfg.seed, cfg.threads)
    dist = torch.distributed.is_available() and torch.distributed.is_initialized()
    rank, world = (torch.distributed.get_rank(), torch.distributed.get_world_size()) if dist else (0, 1)
    device = cfg.torch_device()
    if cfg.device == "auto" and device.type == "cpu" and cfg.precision != "32":
        log.warning("trainer.device=auto found no GPU: training on the CPU in fp32 (bf16 autocast is slower there)")
        cfg = dataclasses.replace(cfg, precision="32")
    if device.type == "cuda":
        device = torch.device("cuda", torch.cuda.current_device())  # this rank's GPU (set from LOCAL_RANK)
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
    batches = Batches(train_ds, cfg.batch_size, gen)
    first = 1
    if snapshot is not None and Path(snapshot).exists():
        first = load_snapshot(Path(snapshot), model, opt, sched, batches) + 1
    wrapped = model
    if dist:
        wrapped = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    if cfg.compile:
        wrapped = compiled(wrapped)  # training steps only: evaluation runs the eager model
    evaluate_on = lambda ds, keep=None: evaluate(model, torch.utils.data.DataLoader(ds, batch_size=cfg.batch_size),
                                                 weights, dt, cfg.channels_last, cfg.precision, keep)
    train_s = wait_s = 0.0  # the training steps' wall time, and the part of it spent waiting for batches
    first_loss, above = None, 0
    for step in range(first, cfg.steps + 1):
        t0 = time.perf_counter()
        batch = shard(next(batches), rank, world)
        t1 = time.perf_counter()
        values = train_step(wrapped, batch, opt, weights, step, optim.grad_clip, cfg.channels_last, cfg.precision)
        sched.step()
        wait_s, train_s = wait_s + t1 - t0, train_s + time.perf_counter() - t0
        first_loss = values["loss"] if first_loss is None else first_loss
        above = above + 1 if cfg.divergence and values["loss"] > cfg.divergence * first_loss else 0
        if above >= cfg.divergence_steps:
            raise Diverged(f"the loss diverged: {values['loss']:.3g} at step {step}, above {cfg.divergence:g} x its "
                           f"first value {first_loss:.3g} for {above} steps; lower optim.lr (now {optim.lr:g}) or "
                           "raise trainer.divergence")
        if rank == 0:
            tracker.log_metrics({**{f"train/{k}": v for k, v in values.items()}, "train/lr": sched.get_last_lr()[0]}, step)
            if step % cfg.eval_every == 0 or step == cfg.steps:
                tracker.log_metrics({f"val/{k}": v for k, v in evaluate_on(val_ds).items()}, step)
            if snapshot is not None and cfg.snapshot_every and step % cfg.snapshot_every == 0 and step < cfg.steps:
                save_snapshot(Path(snapshot), step, model, opt, sched, batches)
    steps_run = cfg.steps - first + 1
    timing = {"time/train_s": train_s, "time/loader_wait_frac": wait_s / train_s if train_s else 0.0,
              "train/samples_per_s": steps_run * cfg.batch_size / train_s if train_s else 0.0}
    final = {f"test/{k}": v for k, v in evaluate_on(test_ds, samples).items()} if rank == 0 else {}
    final.update(timing if rank == 0 and steps_run > 0 else {})
    if rank == 0:
        tracker.log_metrics(final, cfg.steps)
        if checkpoint is not None:
            save_checkpoint(model, checkpoint)
    if dist:
        torch.distributed.barrier()
    return final


