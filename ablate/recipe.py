"""The training recipe as configuration: the trainer, the optimiser and the loss weights (`trainer`, `optim` and
`loss` in conf/). Plain dataclasses that validate themselves and import no torch: composing a config (`ablate.config`)
needs no training engine. The engine and the losses read them."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar


@dataclass
class TrainerConfig:
    RANGES: ClassVar[dict[str, str]] = {
        "steps": ">= 1", "batch_size": ">= 1", "eval_every": ">= 1", "threads": ">= 1", "seed": ">= 0",
        "divergence": ">= 0", "divergence_steps": ">= 1", "snapshot_every": ">= 0", "budget_s": ">= 0",
        "average_last": ">= 0", "devices": ">= 1", "nodes": ">= 1"
    }
    steps: int = 3000
    batch_size: int = 16
    eval_every: int = 500
    threads: int = 2
    seed: int = 0
    # the channels_last memory layout (~1.2x on a CPU); on a CPU a model with a convolution torch 2.13.0 crashes
    # on under it (`channels_last_hazards`) trains contiguous, with a warning
    channels_last: bool = True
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
    # stop training once its steps have taken this many seconds (0: none), then validate and test at the step
    # reached: comparisons at equal wall time (experiment=shapes). The step count then depends on the machine
    budget_s: float = 0.0
    # evaluate, drive and save the mean of the weights over the last this many steps (0: the last step's weights);
    # a variance-reduction lever of docs/variance.md
    average_last: int = 0
    devices: int = 1  # processes per node for DDP, launched with torchrun --nproc_per_node
    nodes: int = 1

    def __post_init__(self) -> None:
        for k in ("steps", "batch_size", "eval_every", "threads", "devices", "nodes"):
            if getattr(self, k) < 1:
                raise ValueError(f"trainer.{k} must be >= 1, got {getattr(self, k)}")
        if self.divergence < 0 or self.divergence_steps < 1:
            raise ValueError("trainer.divergence must be >= 0 (0: off) and trainer.divergence_steps >= 1")
        if self.budget_s < 0:
            raise ValueError(f"trainer.budget_s must be >= 0 (0: no time budget), got {self.budget_s}")
        if self.budget_s and self.devices * self.nodes > 1:
            raise ValueError("trainer.budget_s stops each process on its own clock, so DDP's ranks would stop at "
                             "different steps: set trainer.budget_s=0 or train in one process")
        if not 0 <= self.average_last <= self.steps:
            raise ValueError(f"trainer.average_last must lie in 0..trainer.steps ({self.steps}), got {self.average_last}; "
                             "lower it (trainer.average_last=0: the last step's weights) or raise trainer.steps")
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


@dataclass
class OptimConfig:
    """Adam with an exponentially decaying learning rate (the paper's training), or a cosine decay to zero at
    trainer.steps (lever `cosine`; at the `ablation` budget it trained worse: docs/findings.md)."""
    RANGES: ClassVar[dict[str, str]] = {
        "lr": "(0, 10]", "lr_decay": "(0, 1]", "lr_decay_steps": ">= 1", "grad_clip": "> 0", "eps": "> 0",
        "warmup_steps": ">= 0"
    }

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


@dataclass
class LossWeights:
    RANGES: ClassVar[dict[str, str]] = {
        "waypoint": "[0, 10000]", "offset": "[0, 10000]", "heading": "[0, 10000]", "speed": "[0, 10000]",
        "box": "[0, 10000]", "collision": "[0, 10000]", "onroad": "[0, 10000]", "geometry": "[0, 10000]",
        "perception": "[0, 10000]", "entropy": "[0, 10000]", "waypoint_l1": "[0, 10000]",
        "waypoint_sigma": "[0, 100]"
    }
    waypoint: float = 1.0
    offset: float = 5.0  # offsets are in cells (|o| <= model.offset_reach + 0.5): weighted up to matter next to the cross-entropy
    heading: float = 1.0
    speed: float = 0.2
    box: float = 1.0
    collision: float = 0.5
    onroad: float = 0.5
    geometry: float = 0.5
    perception: float = 1.0
    entropy: float = 0.0  # > 0 pushes attention towards sparse maps (a lever, not in the paper)
    waypoint_l1: float = 0.5  # L1 in metres of the soft-argmax waypoints against the expert's (not in the paper)
    waypoint_sigma: float = 0.0  # > 0: the waypoint target is a Gaussian of this many cells, not one cell (a shape, not a weight)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"loss.{f.name} must be a finite weight >= 0, got {v}")
