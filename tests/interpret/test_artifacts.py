"""The interpretability pass on small untrained models: every artifact is written and opens as an image, the
panel is the same for every variant, the counterfactual scores are finite."""

import json
import math

import cv2
import pytest
from PIL import Image

from ablate.config import load
from ablate.data.cache import build, split_world
from ablate.data.dataset import DrivingDataset
from ablate.interpret import InterpretConfig, interpret
from ablate.models import build_model

CFG = InterpretConfig(episodes=1, episode_s=1.0, counterfactuals=4, pairs_shown=2, failures=2, tile_px=64, deletions=6)


@pytest.fixture(scope="module")
def test_split(tmp_path_factory):
    app = load(["model/feature_net=debug", "data.test.n=12"])
    world = split_world(app.world, app.data, "test")
    path = build(world, app.raster, app.data.test, tmp_path_factory.mktemp("cache"), "test", workers=1, progress=False)
    return app, world, DrivingDataset(path)


@pytest.fixture(scope="module")
def runs(test_split, tmp_path_factory):
    app, world, ds = test_split
    out, cache = {}, tmp_path_factory.mktemp("scenes")
    for v in ("B", "F"):
        model = build_model(load([f"variant={v}", "model/feature_net=debug"]).model, app.raster, app.world)
        folder = tmp_path_factory.mktemp(v)
        out[v] = folder, interpret(model, world, app.raster, CFG, ds, folder, cache)
    out["cache"] = cache
    return out


def _images(folder):
    return sorted(p for p in folder.rglob("*") if p.suffix in (".png", ".gif"))


def _variants(runs):
    return {v: r for v, r in runs.items() if v != "cache"}


@pytest.mark.slow  # the module's interpretability pass over trained runs: 9 s
def test_every_artifact_is_written_and_opens(runs):
    for v, (folder, _) in _variants(runs).items():
        for name in ("gallery.png", "histogram.png", "counterfactual.png", "failures.png", "panel.json",
                     "histogram.json", "episodes.json", "counterfactual.json", "failures.json"):
            assert (folder / name).is_file(), (v, name)
        for p in _images(folder):
            if p.suffix == ".png":
                img = cv2.imread(str(p))
                assert img is not None and img.size and img.std() > 0, p
        ep = json.loads((folder / "episodes.json").read_text())
        with Image.open(folder / ep[0]["gif"]) as gif:
            assert gif.n_frames == ep[0]["frames"] > 1
    assert (runs["F"][0] / "gallery_objects.png").is_file() and not (runs["B"][0] / "gallery_objects.png").exists()


@pytest.mark.slow  # the module's interpretability pass over trained runs: 9 s
def test_the_panel_is_the_same_scenes_for_every_variant_and_covers_every_kind(runs, test_split):
    app = test_split[0]
    panels = {v: json.loads((f / "panel.json").read_text()) for v, (f, _) in _variants(runs).items()}
    keys = {v: [(r["seed"], r["kind"], r["mode"]) for r in p] for v, p in panels.items()}
    assert keys["B"] == keys["F"]
    assert [k for _, k, _ in keys["B"]] == list(app.world.kinds)
    assert all((runs[v][0] / r["file"]).is_file() for v, p in panels.items() for r in p)


@pytest.mark.slow  # the module's interpretability pass over trained runs: 9 s
def test_counterfactual_scores_are_logged_and_bounded(runs):
    for folder, scores in _variants(runs).values():
        assert 1 <= scores["test.cf_pairs"] <= CFG.counterfactuals
        assert 0.0 <= scores["test.cf_jsd"] <= 1.0
        assert math.isfinite(scores["test.cf_traj_change_m"]) and scores["test.cf_expert_change_m"] >= 0
        pairs = json.loads((folder / "counterfactual.json").read_text())["pairs"]
        assert len(pairs) == scores["test.cf_pairs"] and sum("files" in p for p in pairs) == CFG.pairs_shown
        assert all(p["change"].startswith(("without", "light")) for p in pairs)
        assert -1.0 <= scores["test.sanity_rho"] <= 1.0 and scores["test.sanity_pass"] in (0.0, 1.0)
        assert any(k.startswith("test.sanity_rho.") for k in scores)  # one figure per randomised group
        faith = json.loads((folder / "faithfulness.json").read_text())
        assert len(faith["scenes"]) == faith["summary"].get("test.faith_scenes", 0) == scores.get("test.faith_scenes", 0)


def test_a_model_without_attention_is_refused(test_split, tmp_path):
    app, world, ds = test_split
    model = build_model(load(["variant=A", "model/feature_net=debug"]).model, app.raster, app.world)
    with pytest.raises(ValueError, match="no attention to interpret"):
        interpret(model, world, app.raster, CFG, ds, tmp_path)


@pytest.mark.slow  # the module's interpretability pass over trained runs: 9 s
def test_the_scenes_are_made_once_and_a_damaged_cache_is_rebuilt(runs, test_split, caplog):
    from ablate.interpret.scenes import scenes

    app, world, ds = test_split
    files = list(runs["cache"].glob("scenes-*.npz"))
    assert len(files) == 1  # B made them, F reused them
    first = scenes(world, app.raster, CFG, ds.meta(), runs["cache"])
    files[0].write_bytes(b"damaged")
    again = scenes(world, app.raster, CFG, ds.meta(), runs["cache"])
    assert "unreadable" in caplog.text and "rebuilding" in caplog.text
    for name in first:
        assert first[name].rows == again[name].rows
        assert all((a.inputs == b.inputs).all() for a, b in zip(first[name].samples, again[name].samples))


def test_the_test_evaluation_s_maps_are_what_the_scan_would_compute(test_split):
    """The interpretability pass reads the attention maps the test evaluation kept instead of running the split
    again: they must be the same maps, waypoints and scores."""
    import numpy as np
    import torch

    from ablate.evaluation import evaluate
    from ablate.interpret.testsplit import scan
    from ablate.recipe import LossWeights

    app, _, ds = test_split
    torch.manual_seed(0)
    model = build_model(load(["variant=F", "model/feature_net=debug"]).model, app.raster, app.world)
    maps: dict = {}
    evaluate(model, torch.utils.data.DataLoader(ds, batch_size=5), LossWeights(), app.world.dt_s, maps=maps)
    assert set(maps) == {"attention", "object_attention", "waypoints"} and len(maps["attention"]) == len(ds)
    kept, fresh = scan(model, ds, model.grid.stride, maps), scan(model, ds, model.grid.stride)
    assert set(kept) == set(fresh)
    for k in fresh:
        np.testing.assert_allclose(kept[k], fresh[k], rtol=1e-4, atol=1e-5, err_msg=k)
