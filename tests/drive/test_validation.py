"""The validation split's closed loop (`closed_loop.val_scenes`): what a recipe is chosen on, never the test scenes;
driven at the end of training and, with closed_loop.val_every_eval, at every evaluation."""

import dataclasses

import pytest
import torch

from ablate.config import load
from ablate.data.cache import split_world
from ablate.drive.evaluate import Validation
from ablate.models import build_model


def test_a_model_is_driven_on_the_validation_scenes_and_handed_back_in_its_mode():
    app = load(["variant=B", "model/feature_net=debug", "closed_loop.val_scenes=2", "closed_loop.horizon_s=2"])
    torch.manual_seed(0)
    model = build_model(app.model, app.raster, app.world).train()
    val = Validation(split_world(app.world, app.data, "val"), app.data.val.seed_start, app.closed_loop, app.raster, False)
    m = val(model)
    assert model.training  # a model still training stays in training mode
    assert m["val.closed_loop.scenes"] == 2 and 0 <= m["val.closed_loop.score"] <= 1
    assert not any(k.count(".") > 2 for k in m)  # overall only, not per kind
    assert val._scenes is not None and val._scenes.seeds == [app.data.val.seed_start, app.data.val.seed_start + 1]
    assert val(model.eval()) == m and not model.training  # the expert's drives made once; the same model drives alike


def test_more_validation_scenes_than_the_split_has_is_refused():
    from ablate.config import ConfigError

    with pytest.raises((ConfigError, ValueError), match="closed_loop.val_scenes=9 exceeds the validation split's 8"):
        load(["closed_loop.val_scenes=9", "data.val.n=8"])


def test_fit_drives_at_every_evaluation_when_asked(tmp_path):
    """fit's on_eval: called at each evaluation but the last with the model, its metrics logged at that step (the
    final weights are driven once, by the caller)."""
    from ablate.data import SplitConfig, build
    from ablate.data.dataset import DrivingDataset
    from ablate.engine import MemoryTracker, fit
    from ablate.recipe import LossWeights, OptimConfig, TrainerConfig

    app = load(["variant=A", "model/feature_net=debug"])
    ds = {s: DrivingDataset(build(app.world, app.raster, SplitConfig(start, n), tmp_path, s, workers=1, progress=False))
          for s, start, n in (("train", 0, 4), ("val", 10_000, 2), ("test", 20_000, 2))}
    model = build_model(app.model, app.raster, app.world)
    calls = []
    tracker = MemoryTracker()
    fit(model, ds["train"], ds["val"], ds["test"], dataclasses.replace(TrainerConfig(), steps=6, batch_size=2,
        eval_every=2, threads=1, snapshot_every=0), OptimConfig(), LossWeights(), tracker, app.world.dt_s,
        on_eval=lambda m: calls.append(m.training) or {"val.closed_loop.score": 0.5})
    assert len(calls) == 2 and [s for s, v in tracker.history if "val.closed_loop.score" in v] == [2, 4]
