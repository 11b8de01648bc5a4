"""Training and evaluation as plain functions. Metrics go to a Tracker; nothing here imports MLflow."""

from __future__ import annotations

import dataclasses
import io
import logging
import math
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from ablate import losses, metrics
from ablate.fs import atomic_write
from ablate.losses import LossWeights
from ablate.models import decode
from ablate.models.driver import Driver, DriverOutput
from ablate.raster.channels import target_names
from ablate.world import KINDS
from ablate.world.scenarios import EGO_LENGTH_M, EGO_WIDTH_M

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
    trainer.steps (what a short budget can afford: the last steps at a small rate fit the offsets)."""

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


def _prepare(batch: dict[str, torch.Tensor], channels_last: bool, device: torch.device | None = None) -> torch.Tensor:
    x = batch["inputs"] if device is None else batch["inputs"].to(device, non_blocking=True)
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x


def _autocast(device: torch.device, precision: str):
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


def train_step(model: Driver, batch: dict[str, torch.Tensor], opt: torch.optim.Optimizer, weights: LossWeights,
               step: int, grad_clip: float = 10.0, channels_last: bool = False, precision: str = "32") -> dict[str, float]:
    """One optimiser step. `model` may be wrapped in DistributedDataParallel (its gradients are then averaged)."""
    core = getattr(model, "module", model)
    device = next(core.parameters()).device
    batch = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
    model.train()
    with _autocast(device, precision):
        out = model(_prepare(batch, channels_last), _speed(batch))
    out = _float(out)
    loss, terms = losses.total(out, losses.targets(batch, core.grid, core.steps, weights.waypoint_sigma), weights)
    if not torch.isfinite(loss):
        bad = ", ".join(f"{k}={v.item():.3g}" for k, v in terms.items() if not torch.isfinite(v)) or "the weighted sum"
        raise NonFiniteLoss(f"the loss became {loss.item()} at step {step} ({bad}); lower optim.lr or check the data")
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    opt.step()
    return {"loss": loss.item(), **{f"loss_{k}": v.item() for k, v in terms.items()}}


def _float(out: DriverOutput, device: torch.device | None = None) -> DriverOutput:
    """Autocast's bf16 outputs back to fp32 (losses and metrics in full precision), optionally moved."""
    moved = {f.name: (v.float() if v.is_floating_point() else v).to(device or v.device) if isinstance(v, torch.Tensor) else v
             for f in dataclasses.fields(out) for v in [getattr(out, f.name)]}
    return DriverOutput(**moved)


DECISION_M = 1.0  # a sample is a decision when the expert's plan departs from constant velocity by more than this
RATIO_FLOOR_M = 0.01  # ADE / CV is not given (NaN) where CV's ADE is below this: a standing ego, CV exact


@torch.no_grad()
def evaluate(model: Driver, loader, weights: LossWeights, dt: float, channels_last: bool = False,
             precision: str = "32", samples: dict[str, np.ndarray] | None = None) -> dict[str, float]:
    """Every metric over a split: the model's and the constant-velocity baseline's ADE/FDE, collision,
    off-road, attention entropy and the causal-attention scores, the loss terms (computed on the CPU), and
    the diagnostics of the decoder: per future step, per decoder, on decision samples and the rest, per
    scenario kind. `samples`, when given, receives the per-sample values (for paired comparisons)."""
    device = next(model.parameters()).device
    model.eval()
    grid, K = model.grid, model.steps
    names = target_names(K)
    k0 = names.index("objects_k1")
    rows: dict[str, list[torch.Tensor]] = {}

    def add(name: str, v: torch.Tensor) -> None:
        rows.setdefault(name, []).append(v.detach().float().reshape(len(v), -1).squeeze(1))

    for batch in loader:
        with _autocast(device, precision):
            out = model(_prepare(batch, channels_last, device), _speed(batch, device))
        out = _float(out, torch.device("cpu"))
        t = losses.targets(batch, grid, K, weights.waypoint_sigma)
        _, terms = losses.total(out, t, weights)
        for k, v in terms.items():
            add(f"loss_{k}", v.expand(len(batch["inputs"])))
        gt = batch["ego_future"][..., :2].float()
        cv = metrics.constant_velocity(batch["ego_past"].float(), K, dt)
        add("ade", metrics.ade(out.waypoints, gt))
        add("fde", metrics.fde(out.waypoints, gt))
        add("cv_ade", metrics.ade(cv, gt))
        add("cv_fde", metrics.fde(cv, gt))
        add("_ade_k", (out.waypoints - gt).norm(dim=-1))  # (N, K)
        add("_cv_ade_k", (cv - gt).norm(dim=-1))
        add("_top1_k", (out.waypoint_logits.flatten(2).argmax(-1) == t.cell).float())
        add("ade_centre", metrics.ade(decode.argmax_centre(out.waypoint_logits, out.offset, grid), gt))
        add("ade_true_cell", metrics.ade(decode.true_cell(out.offset, t.cell, grid), gt))
        add("ade_soft", metrics.ade(out.soft_waypoints, gt))
        add("speed_error_mps", metrics.implied_speed_error(out.waypoints, gt, dt))
        add("_decision", metrics.decision(gt, cv, DECISION_M))
        tg = batch["targets"].float() / 255.0
        masks = metrics.box_masks(out.waypoints, out.headings, EGO_LENGTH_M, EGO_WIDTH_M, grid.size_px, grid.m_per_px,
                                  grid.ego_ahead_frac)
        col, rate = metrics.collision(masks, tg[:, k0 : k0 + K], grid.m_per_px)
        add("collision_m2", col)
        add("collision_rate", rate)
        add("offroad_rate", metrics.offroad(masks, tg[:, names.index("drivable")]))
        add("_kind", batch["kind"])
        add("_nonroad", batch["cause_kinds"][:, 1:].any(1))  # some cause other than the road ahead
        for name, alpha in (("", out.attention), ("object_", out.object_attention)):
            if alpha is None:
                continue
            s, s_norm = metrics.entropy(alpha)
            add(f"{name}entropy", s)
            add(f"{name}entropy_norm", s_norm)
            for k, v in metrics.cause_scores(alpha, t.cause).items():
                add(f"{name}{k}", v)
    cat = {k: torch.cat(v) for k, v in rows.items()}
    if samples is not None:
        samples.update({k.lstrip("_"): v.numpy() for k, v in cat.items() if not k.startswith("loss_")})
    kind, decision, nonroad = cat.pop("_kind").long(), cat.pop("_decision").bool(), cat.pop("_nonroad").bool()
    out_metrics = {}
    out_metrics["top1"] = _finite_mean(cat["_top1_k"])
    for name in ("ade", "cv_ade", "top1"):  # per future step k: `ade_k3`
        for i, per_k in enumerate(cat.pop(f"_{name}_k").T, 1):
            out_metrics[f"{name}_k{i}"] = _finite_mean(per_k)
    for k, v in cat.items():
        out_metrics[k] = _finite_mean(v)
        if "cause_" in k:  # the causal-attention scores per scenario kind too: `cause_lift.traffic_light`
            for i, name in enumerate(KINDS):
                if (kind == i).any():
                    out_metrics[f"{k}.{name}"] = _finite_mean(v[kind == i])
            if nonroad.any():  # the headline: causes that are not the road itself
                out_metrics[f"{k}.nonroad"] = _finite_mean(v[nonroad])
    # ADE against constant velocity where the expert decides something (brakes, nudges, turns) and on the rest
    subsets = {"": torch.ones_like(decision), "decision_": decision, "rest_": ~decision}
    subsets.update({f"{name}.": kind == i for i, name in enumerate(KINDS)})
    for prefix, m in subsets.items():
        if not m.any():
            continue
        key = (lambda x: f"{x}.{prefix[:-1]}") if prefix.endswith(".") else (lambda x: f"{prefix}{x}")
        a, c = _finite_mean(cat["ade"][m]), _finite_mean(cat["cv_ade"][m])
        out_metrics.update({key("ade"): a, key("cv_ade"): c, key("ade_ratio"): a / c if c > RATIO_FLOOR_M else float("nan")})
    out_metrics["decision_share"] = float(decision.float().mean())
    return out_metrics


def _speed(batch: dict[str, torch.Tensor], device: torch.device | None = None) -> torch.Tensor:
    """The ego's current speed (m/s), for models that take it (model.ego_speed)."""
    v = batch["ego_past"][:, -1, 3].float()
    return v if device is None else v.to(device, non_blocking=True)


def _finite_mean(v: torch.Tensor) -> float:
    finite = v[torch.isfinite(v)]
    return float(finite.mean()) if len(finite) else float("nan")


class Batches:
    """Shuffled batches, epoch after epoch, with a position that can be saved and restored exactly: the
    generator's state at the epoch's start, the epoch and the batch within it."""

    def __init__(self, ds, batch_size: int, gen: torch.Generator) -> None:
        self.ds, self.batch_size, self.gen = ds, batch_size, gen
        self.epoch, self.pos, self.start = 0, 0, gen.get_state()
        self._perm: torch.Tensor | None = None

    def state(self) -> dict:
        return {"epoch": self.epoch, "pos": self.pos, "gen": self.start}

    def restore(self, state: dict) -> None:
        self.epoch, self.pos, self.start, self._perm = state["epoch"], state["pos"], state["gen"], None

    def __next__(self) -> dict[str, torch.Tensor]:
        n = len(self.ds)
        per_epoch = n // self.batch_size if n >= self.batch_size else 1  # drop the last partial batch
        if self.pos >= per_epoch:
            self.epoch, self.pos, self._perm = self.epoch + 1, 0, None
            self.start = self.gen.get_state()
        if self._perm is None:
            self.gen.set_state(self.start)
            if hasattr(self.ds, "set_epoch"):
                self.ds.set_epoch(self.epoch)
            self._perm = torch.randperm(n, generator=self.gen)
        idx = self._perm[self.pos * self.batch_size : (self.pos + 1) * self.batch_size]
        self.pos += 1
        return torch.utils.data.default_collate([self.ds[int(i)] for i in idx])


def _shard(batch: dict[str, torch.Tensor], rank: int, world: int) -> dict[str, torch.Tensor]:
    """This process's contiguous share of the global batch (DDP then averages the gradients)."""
    if world == 1:
        return batch
    n = len(batch["inputs"]) // world
    return {k: v[rank * n : (rank + 1) * n] for k, v in batch.items()}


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
        first = _load_snapshot(Path(snapshot), model, opt, sched, batches) + 1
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
        batch = _shard(next(batches), rank, world)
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
                _save_snapshot(Path(snapshot), step, model, opt, sched, batches)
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


def _save_snapshot(path: Path, step: int, model, opt, sched, batches: Batches) -> None:
    state = {"step": step, "model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
             "batches": batches.state(), "torch_rng": torch.get_rng_state()}
    _save(state, path)


def _load_snapshot(path: Path, model, opt, sched, batches: Batches) -> int:
    try:
        state = torch.load(path, map_location=next(model.parameters()).device, weights_only=True)
    except Exception as err:
        raise OSError(f"the training snapshot {path} is unreadable ({err.__class__.__name__}); delete it to start "
                      "this job over") from None
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["opt"])
    sched.load_state_dict(state["sched"])
    batches.restore({**state["batches"], "gen": state["batches"]["gen"].cpu()})
    torch.set_rng_state(state["torch_rng"].cpu())
    return int(state["step"])


def save_checkpoint(model: torch.nn.Module, path: Path) -> None:
    _save({k: v.contiguous() for k, v in model.state_dict().items()}, Path(path))


def _save(obj, path: Path) -> None:
    """torch.save, whole or not at all (torch's own file writer fails with an opaque RuntimeError on a full disk)."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write(path, buf.getbuffer())


def load_checkpoint(model: torch.nn.Module, path: Path) -> None:
    model.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
