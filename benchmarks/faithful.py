"""What the faithfulness measures (ablate/interpret/faithful.py) cost a job: B and F at the CPU default, freshly
initialised (the cost hardly depends on the weights), one thread: the sanity check on 64 random inputs, deletion by
re-simulation over the first 24 test scenes.

    python benchmarks/faithful.py
"""

from __future__ import annotations

import time

import numpy as np
import torch


def main() -> None:
    from ablate.config import load
    from ablate.data.cache import split_world
    from ablate.interpret.artifacts import forward
    from ablate.interpret.faithful import deletion, sanity
    from ablate.models import build_model
    from ablate.raster.channels import channel_names

    torch.set_num_threads(1)
    for variant in ("B", "F"):
        app = load([f"variant={variant}", "data=default", "trainer=cpu"])
        torch.manual_seed(0)
        model = build_model(app.model, app.raster, app.world)
        C, n = len(channel_names(app.world.past_frames)), app.raster.size_px
        x = np.random.default_rng(0).integers(0, 255, (app.interpret.sanity_samples, C, n, n), dtype=np.uint8)
        speeds = np.full(len(x), 8.0, np.float32)
        t0 = time.perf_counter()
        got = sanity(model, lambda m, x=x, speeds=speeds: forward(m, x, speeds)["attention"])
        print(f"{variant} sanity check: {time.perf_counter() - t0:.1f} s; " + ", ".join(
            f"{k.removeprefix('test.')} {v:.3f}" for k, v in got.items()))
        t0 = time.perf_counter()
        world = split_world(app.world, app.data, "test")
        _, faith = deletion(model, world, app.raster, list(app.data.test.seeds)[: app.interpret.deletions],
                            model.grid.stride)
        print(f"{variant} deletion ({app.interpret.deletions} scenes tried): {time.perf_counter() - t0:.1f} s; " + ", ".join(
            f"{k.removeprefix('test.')} {v:.3f}" for k, v in faith.items()), flush=True)


if __name__ == "__main__":
    main()
