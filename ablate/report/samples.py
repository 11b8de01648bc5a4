"""Per-sample test metrics of a run (`samples/test_samples.npz`): what paired comparisons between variants read."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ablate import tracking

SAMPLES_FILE = "test_samples.npz"
MAPS_KEPT = 64  # the attention maps of a run's first test samples, kept (float16) for their stability across seeds


def write_samples(path: Path, samples: dict[str, np.ndarray]) -> None:
    """Whole or absent: written beside its place and renamed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **samples)  # type: ignore[arg-type]  # numpy types **kwds as allow_pickle
    tmp.replace(path)


def read_samples(store, run_id: str) -> dict[str, np.ndarray] | None:
    """A run's per-sample test metrics, or None when it has none (a run from before they were kept)."""
    with tempfile.TemporaryDirectory() as tmp:
        local = tracking.fetch_artifact(store, run_id, f"samples/{SAMPLES_FILE}", Path(tmp))
        if local is None:
            return None
        with np.load(local, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
