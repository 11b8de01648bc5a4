"""Interpretability artifacts of a trained model: overlays on a fixed panel, distributions, attention over
time, counterfactual pairs and failure cases; `interpret` writes them all and returns the scores."""

from __future__ import annotations

from pathlib import Path

from ablate.interpret.config import InterpretConfig

__all__ = ["InterpretConfig", "interpret"]


def interpret(model, world, raster, cfg: InterpretConfig, test_ds, out: Path | str,
              cache: Path | str | None = None, maps: dict | None = None, samples: dict | None = None,
              world_scenes: bool = True) -> dict[str, float]:
    """Write every artifact under `out` for a model with attention; the counterfactual scores (test.cf_*) and the
    model-randomisation sanity check's and deletion's (test.sanity_*, test.faith*: ablate/interpret/faithful.py) are
    returned for logging. `cache`: a folder where the scenes (the same for
    every variant) are kept after the first variant simulated and rendered them. `maps`: the test split's
    attention maps and waypoints where the evaluation kept them (`evaluate(maps=...)`), else computed here.
    `samples`, where given, receives the deletions' per-scene values (faith_gain_m, faith_scene, faith_kind), for
    the claims' paired tests. `world_scenes` False (a log's test split, whose scenes no world can replay or change):
    the panel, the episodes, the counterfactual pairs and the deletions are left out (their scores n/a); the
    distributions, the failure cases and the sanity check stay."""
    from ablate.interpret.artifacts import Painter, episodes, panel
    from ablate.interpret.counterfactual import counterfactuals
    from ablate.interpret.scenes import scenes
    from ablate.interpret.testsplit import failures, histogram, scan

    if model.cfg.attention == "none":
        raise ValueError("this model has no attention to interpret; interpret runs for variants B-F")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paint = Painter(raster, model.grid.stride, cfg.tile_px)
    meta = test_ds.meta()
    summary: dict[str, float] = {}
    if world_scenes:
        groups = scenes(world, raster, cfg, meta, None if cache is None else Path(cache))
        panel(model, groups["panel"], len(world.kinds), paint, out)
        episodes(model, [groups[f"drive{e}"] for e in range(cfg.episodes)], cfg.strip_every, world.dt_s, paint, out)
    res = scan(model, test_ds, model.grid.stride, maps)
    histogram(res, out, f"attention weights over {len(meta)} test scenes")
    failures(res, test_ds, meta, cfg.failures, paint, out)
    if world_scenes:
        _, summary = counterfactuals(model, groups["pairs"], cfg.pairs_shown, paint, out)
    if cfg.sanity_samples:
        from ablate.interpret.artifacts import forward
        from ablate.interpret.faithful import sanity

        n = min(cfg.sanity_samples, len(test_ds))
        inputs, speeds = test_ds.arrays["inputs"][:n], test_ds.arrays["ego_past"][:n, -1, 3]
        summary.update(sanity(model, lambda m: forward(m, inputs, speeds)["attention"]))
    if cfg.deletions and world_scenes:
        from ablate.interpret.artifacts import write_json
        from ablate.interpret.faithful import deletion

        rows, faith = deletion(model, world, raster, [m["seed"] for m in meta][: cfg.deletions], model.grid.stride)
        write_json(out / "faithfulness.json", {"scenes": rows, "summary": faith})
        summary.update(faith)
        if samples is not None and rows:
            import numpy as np

            from ablate.world import KINDS

            kinds = {m["seed"]: m["kind"] for m in meta}
            samples["faith_gain_m"] = np.array([r["attended_change_m"] - r["control_change_m"] for r in rows], np.float32)
            samples["faith_scene"] = np.array([r["seed"] for r in rows], np.int64)
            samples["faith_kind"] = np.array([KINDS.index(kinds[r["seed"]]) for r in rows], np.int64)
    return summary
