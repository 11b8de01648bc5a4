"""Training batches: shuffled epoch after epoch with a position that survives a restart, and a rank's share."""

from __future__ import annotations

import torch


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


def shard(batch: dict[str, torch.Tensor], rank: int, world: int) -> dict[str, torch.Tensor]:
    """This process's contiguous share of the global batch (DDP then averages the gradients)."""
    if world == 1:
        return batch
    n = len(batch["inputs"]) // world
    return {k: v[rank * n : (rank + 1) * n] for k, v in batch.items()}
