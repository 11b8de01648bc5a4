"""A torch Dataset over one cache folder (memory-mapped; opened lazily so DataLoader workers share nothing)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from ablate.data.cache import array_specs
from ablate.raster import CHANNELS

EGO_PAST = CHANNELS.index("ego_past")


class DrivingDataset(torch.utils.data.Dataset):
    """Samples as dicts of tensors: inputs (C, H, W) uint8, targets (T, H, W) uint8, vectors float32.

    `past_dropout` blanks the past-poses channel of a sample with that probability (ChauffeurNet's
    remedy for copying the past), drawn from (seed, epoch, index) so runs repeat exactly.
    """

    def __init__(self, folder: Path | str, past_dropout: float = 0.0, seed: int = 0) -> None:
        self.folder = Path(folder)
        manifest = json.loads((self.folder / "manifest.json").read_text())
        self.n = int(manifest["n"])
        self.names = [n[:-4] for n in manifest["files"] if n.endswith(".npy")]
        self.past_dropout, self.seed, self.epoch = past_dropout, seed, 0
        self._arrays: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return self.n

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        if self._arrays is None:
            self._arrays = {n: np.load(self.folder / f"{n}.npy", mmap_mode="r") for n in self.names}
        return self._arrays

    def meta(self) -> list[dict]:
        with open(self.folder / "meta.jsonl") as f:
            return [json.loads(line) for line in f]

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if not -self.n <= i < self.n:
            raise IndexError(f"sample {i} out of range for {self.n} samples")
        out = {n: torch.from_numpy(np.array(a[i])) for n, a in self.arrays.items()}
        if self.past_dropout > 0:
            rng = np.random.default_rng([self.seed, self.epoch, i % self.n])
            if rng.random() < self.past_dropout:
                out["inputs"][EGO_PAST] = 0
        return out


__all__ = ["DrivingDataset", "array_specs"]
