"""Interpretability artifacts of a trained model: overlays on a fixed panel, distributions, attention over
time, counterfactual pairs and failure cases; `interpret` writes them all and returns the scores."""

from __future__ import annotations

import time
from pathlib import Path

from ablate.interpret.config import InterpretConfig

__all__ = ["InterpretConfig", "interpret"]


def interpret(model, world, raster, cfg: InterpretConfig, test_ds, out: Path | str) -> dict[str, float]:
    """Write every artifact under `out` for a model with attention; the counterfactual scores (test.cf_*)
    and the pass's own wall time are returned for logging."""
    from ablate.interpret.artifacts import Painter, episodes, panel
    from ablate.interpret.counterfactual import counterfactuals
    from ablate.interpret.testsplit import failures, histogram, scan

    if model.cfg.attention == "none":
        raise ValueError("this model has no attention to interpret; interpret runs for variants B-F")
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paint = Painter(raster, model.grid.stride, cfg.tile_px)
    panel(model, world, raster, cfg, paint, out)
    episodes(model, world, raster, cfg, paint, out)
    meta = test_ds.meta()
    res = scan(model, test_ds, model.grid.stride)
    histogram(res, out, f"attention weights over {len(meta)} test scenes")
    failures(res, test_ds, meta, cfg.failures, paint, out)
    _, summary = counterfactuals(model, world, raster, cfg, paint, meta, out)
    return {**summary, "time.interpret_s": time.perf_counter() - t0}
