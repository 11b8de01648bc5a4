"""Training and evaluation as plain functions. Metrics go to a Tracker; nothing here imports MLflow."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Protocol

import numpy as np
import torch

from ablate import losses, metrics
from ablate.losses import LossWeights
from ablate.models.driver import Driver
from ablate.raster.channels import target_names
from ablate.world import KINDS
from ablate.world.scenarios import EGO_LENGTH_M, EGO_WIDTH_M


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


@dataclass
class TrainerConfig:
    steps: int = 300
    batch_size: int = 16
    eval_every: int = 100
    threads: int = 2
    seed: int = 0
    # channels_last aborted or segfaulted the backward pass of torch 2.13.0's CPU build in 7 of 8 tries;
    # an option for GPUs, off by default
    channels_last: bool = False

    def __post_init__(self) -> None:
        for k in ("steps", "batch_size", "eval_every", "threads"):
            if getattr(self, k) < 1:
                raise ValueError(f"trainer.{k} must be >= 1, got {getattr(self, k)}")


@dataclass
class OptimConfig:
    """Adam with an exponentially decaying learning rate (the paper's training)."""

    lr: float = 1e-3
    lr_decay: float = 0.5  # the learning rate is multiplied by this every lr_decay_steps (exponentially)
    lr_decay_steps: int = 1000
    grad_clip: float = 10.0

    def __post_init__(self) -> None:
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"optim.lr must be a positive number, got {self.lr}")
        if not 0 < self.lr_decay <= 1:
            raise ValueError(f"optim.lr_decay must lie in (0, 1], got {self.lr_decay}")
        if self.lr_decay_steps < 1 or self.grad_clip <= 0:
            raise ValueError("optim.lr_decay_steps must be >= 1 and optim.grad_clip > 0")


def seed_everything(seed: int, threads: int) -> torch.Generator:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    return torch.Generator().manual_seed(seed)


def _prepare(batch: dict[str, torch.Tensor], channels_last: bool) -> torch.Tensor:
    x = batch["inputs"]
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x


def train_step(model: Driver, batch: dict[str, torch.Tensor], opt: torch.optim.Optimizer, weights: LossWeights,
               step: int, grad_clip: float = 10.0, channels_last: bool = False) -> dict[str, float]:
    model.train()
    out = model(_prepare(batch, channels_last))
    loss, terms = losses.total(out, losses.targets(batch, model.grid, model.steps), weights)
    if not torch.isfinite(loss):
        bad = ", ".join(f"{k}={v.item():.3g}" for k, v in terms.items() if not torch.isfinite(v)) or "the weighted sum"
        raise NonFiniteLoss(f"the loss became {loss.item()} at step {step} ({bad}); lower trainer.lr or check the data")
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    opt.step()
    return {"loss": loss.item(), **{f"loss_{k}": v.item() for k, v in terms.items()}}


@torch.no_grad()
def evaluate(model: Driver, loader, weights: LossWeights, dt: float, channels_last: bool = False) -> dict[str, float]:
    """Every metric over a split: the model's and the constant-velocity baseline's ADE/FDE, collision,
    off-road, attention entropy and the causal-attention scores, and the loss terms."""
    model.eval()
    grid, K = model.grid, model.steps
    names = target_names(K)
    k0 = names.index("objects_k1")
    rows: dict[str, list[torch.Tensor]] = {}

    def add(name: str, v: torch.Tensor) -> None:
        rows.setdefault(name, []).append(v.detach().float().reshape(-1))

    for batch in loader:
        out = model(_prepare(batch, channels_last))
        t = losses.targets(batch, grid, K)
        _, terms = losses.total(out, t, weights)
        for k, v in terms.items():
            add(f"loss_{k}", v.expand(len(batch["inputs"])))
        gt = batch["ego_future"][..., :2].float()
        add("ade", metrics.ade(out.waypoints, gt))
        add("fde", metrics.fde(out.waypoints, gt))
        cv = metrics.constant_velocity(batch["ego_past"].float(), K, dt)
        add("cv_ade", metrics.ade(cv, gt))
        add("cv_fde", metrics.fde(cv, gt))
        tg = batch["targets"].float() / 255.0
        masks = metrics.box_masks(out.waypoints, out.headings, EGO_LENGTH_M, EGO_WIDTH_M, grid.size_px, grid.m_per_px,
                                  grid.ego_ahead_frac)
        col, rate = metrics.collision(masks, tg[:, k0 : k0 + K], grid.m_per_px)
        add("collision_m2", col)
        add("collision_rate", rate)
        add("offroad_rate", metrics.offroad(masks, tg[:, names.index("drivable")]))
        add("_kind", batch["kind"])
        for name, alpha in (("", out.attention), ("object_", out.object_attention)):
            if alpha is None:
                continue
            s, s_norm = metrics.entropy(alpha)
            add(f"{name}entropy", s)
            add(f"{name}entropy_norm", s_norm)
            for k, v in metrics.cause_scores(alpha, t.cause).items():
                add(f"{name}{k}", v)
    kind = torch.cat(rows.pop("_kind")).long()
    out_metrics = {}
    for k, v in rows.items():
        v = torch.cat(v)
        out_metrics[k] = _finite_mean(v)
        if "cause_" in k:  # the causal-attention scores per scenario kind too: `cause_lift.traffic_light`
            for i, name in enumerate(KINDS):
                if (kind == i).any():
                    out_metrics[f"{k}.{name}"] = _finite_mean(v[kind == i])
    return out_metrics


def _finite_mean(v: torch.Tensor) -> float:
    finite = v[torch.isfinite(v)]
    return float(finite.mean()) if len(finite) else float("nan")


def _batches(ds, batch_size: int, gen: torch.Generator) -> Iterator[dict[str, torch.Tensor]]:
    epoch = 0
    while True:
        if hasattr(ds, "set_epoch"):
            ds.set_epoch(epoch)
        loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=True, drop_last=len(ds) >= batch_size,
                                             generator=gen)
        yield from loader
        epoch += 1


def fit(model: Driver, train_ds, val_ds, test_ds, cfg: TrainerConfig, optim: OptimConfig, weights: LossWeights,
        tracker: Tracker, dt: float, checkpoint: Path | None = None) -> dict[str, float]:
    """Adam with exponential learning-rate decay; periodic validation; a final test; a checkpoint.
    Seed the model's construction too (`seed_everything` before `build_model`) for a repeatable run."""
    gen = seed_everything(cfg.seed, cfg.threads)
    if cfg.channels_last:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=optim.lr)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=optim.lr_decay ** (1.0 / optim.lr_decay_steps))
    evaluate_on = lambda ds: evaluate(model, torch.utils.data.DataLoader(ds, batch_size=cfg.batch_size), weights, dt,
                                      cfg.channels_last)
    batches = _batches(train_ds, cfg.batch_size, gen)
    for step in range(1, cfg.steps + 1):
        values = train_step(model, next(batches), opt, weights, step, optim.grad_clip, cfg.channels_last)
        sched.step()
        tracker.log_metrics({**{f"train/{k}": v for k, v in values.items()}, "train/lr": sched.get_last_lr()[0]}, step)
        if step % cfg.eval_every == 0 or step == cfg.steps:
            tracker.log_metrics({f"val/{k}": v for k, v in evaluate_on(val_ds).items()}, step)
    final = {f"test/{k}": v for k, v in evaluate_on(test_ds).items()}
    tracker.log_metrics(final, cfg.steps)
    if checkpoint is not None:
        save_checkpoint(model, checkpoint)
    return final


def save_checkpoint(model: torch.nn.Module, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({k: v.contiguous() for k, v in model.state_dict().items()}, tmp)
    tmp.replace(path)  # never a half-written checkpoint


def load_checkpoint(model: torch.nn.Module, path: Path) -> None:
    model.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
