"""A golden loss curve: the first losses of a seeded training of the debug config (variant F, every branch) on
real scenes, stored in tests/golden/ and compared to a tolerance. A change that alters training (the world, the
rasters, the model, a loss, the optimiser, the batching) shows here, not by guesswork. When the change is meant,
regenerate the file and commit it with the change:

    ABLATE_UPDATE_GOLDEN=1 python -m pytest tests/test_golden.py
"""

import json
import os
from pathlib import Path

import pytest

from ablate.config import load
from ablate.data import SplitConfig, build
from ablate.data.dataset import DrivingDataset
from ablate.engine import MemoryTracker, fit, seed_everything
from ablate.models import build_model
from ablate.recipe import LossWeights, OptimConfig, TrainerConfig

GOLDEN = Path(__file__).parent / "golden" / "debug_F_losses.json"
STEPS = 8
RTOL = 1e-3  # one CPU torch build, one thread: bit-equal in practice; the tolerance absorbs kernel-order noise


def curve(tmp: Path) -> list[float]:
    app = load(["variant=F", "model/feature_net=debug"])
    splits = {s: DrivingDataset(build(app.world, app.raster, SplitConfig(start, n), tmp, s, workers=1, progress=False))
              for s, start, n in (("train", 0, 16), ("val", 10_000, 4), ("test", 20_000, 4))}
    seed_everything(0, 1)
    model = build_model(app.model, app.raster, app.world)
    tracker = MemoryTracker()
    cfg = TrainerConfig(steps=STEPS, batch_size=4, eval_every=10**6, threads=1, snapshot_every=0)
    fit(model, splits["train"], splits["val"], splits["test"], cfg, OptimConfig(), LossWeights(), tracker, app.world.dt_s)
    return [values["train/loss"] for _, values in tracker.history if "train/loss" in values]


def test_the_debug_loss_curve_matches_the_golden_one(tmp_path):
    losses = curve(tmp_path)
    assert len(losses) == STEPS
    if os.environ.get("ABLATE_UPDATE_GOLDEN"):
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps({"steps": STEPS, "losses": losses}, indent=1) + "\n")
    golden = json.loads(GOLDEN.read_text())["losses"]
    assert losses == pytest.approx(golden, rel=RTOL), (
        "training changed: the debug config's first losses differ from tests/golden/debug_F_losses.json; if the change "
        "is meant, regenerate it (ABLATE_UPDATE_GOLDEN=1 python -m pytest tests/test_golden.py) and commit it")
