"""Training batches: shuffled epoch after epoch with a position that survives a restart, and a rank's share."""

from __future__ import annotations

import numpy as np
import torch

from ablate import metrics


def decision_weights(ds, dt: float, weight: float) -> torch.Tensor | None:
    """Per-sample drawing weights for `Batches`: `weight` for a decision sample, 1 for the rest (None at 1: the
    plain shuffle). A decision is evaluation's: the expert's plan departs from constant velocity by more than
    metrics.DECISION_M at some step (braking, yielding, nudging, turning, setting off). Read from the dataset's own
    arrays, so that a restarted run draws the same."""
    if weight == 1.0:
        return None
    past = torch.from_numpy(np.array(ds.arrays["ego_past"], dtype=np.float32))  # a copy of the memory map
    future = torch.from_numpy(np.array(ds.arrays["ego_future"][..., :2], dtype=np.float32))
    cv = metrics.constant_velocity(past, future.shape[1], dt)
    return torch.where(metrics.decision(future, cv), weight, 1.0).double()


class Batches:
    """Shuffled batches, epoch after epoch, with a position that can be saved and restored exactly: the
    generator's state at the epoch's start, the epoch and the batch within it. `weights` (one per sample): an
    epoch is len(ds) draws with replacement in proportion to them instead of a permutation (data.decision_weight)."""

    def __init__(self, ds, batch_size: int, gen: torch.Generator, weights: torch.Tensor | None = None) -> None:
        if weights is not None and (len(weights) != len(ds) or not bool((weights > 0).all())):
            raise ValueError(f"Batches: need one positive weight per sample ({len(ds)}), got {len(weights)}")
        self.ds, self.batch_size, self.gen, self.weights = ds, batch_size, gen, weights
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
            self._perm = (torch.randperm(n, generator=self.gen) if self.weights is None else
                          torch.multinomial(self.weights, n, replacement=True, generator=self.gen))
        idx = self._perm[self.pos * self.batch_size : (self.pos + 1) * self.batch_size]
        self.pos += 1
        return torch.utils.data.default_collate([self.ds[int(i)] for i in idx])


def shard(batch: dict[str, torch.Tensor], rank: int, world: int) -> dict[str, torch.Tensor]:
    """This process's contiguous share of the global batch (DDP then averages the gradients)."""
    if world == 1:
        return batch
    n = len(batch["inputs"]) // world
    return {k: v[rank * n : (rank + 1) * n] for k, v in batch.items()}
