"""What a round of expert-labelled recovery data (data.recovery, conf/recipe/dagger.yaml) costs on this machine:
A and F at the CPU default, freshly initialised (the cost of a round hardly depends on the weights, but an
untrained model's drives end early, so a trained one labels more states: the states per second is the figure to
carry over), one round of `--scenes` training scenes.

    python benchmarks/recovery.py [--scenes 32] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import torch


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--scenes", type=int, default=32)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()

    from ablate.config import load
    from ablate.data.cache import split_world
    from ablate.drive.recovery import collect
    from ablate.drive.rollout import ModelPolicy
    from ablate.models import build_model

    torch.set_num_threads(a.threads)
    print(f"one round of {a.scenes} training scenes, {a.threads} thread(s), fresh models at the CPU default")
    print("| variant | states labelled | drives ended early | round (s) | states per s |")
    print("|---|---|---|---|---|")
    for variant in ("A", "F"):
        app = load([f"variant={variant}", "data=default", "trainer=cpu"])
        torch.manual_seed(0)
        model = build_model(app.model, app.raster, app.world)
        cfg = app.data.recovery.__class__(rounds=1, scenes=a.scenes)
        world = split_world(app.world, app.data, "train")
        t0 = time.perf_counter()
        arrays, metas, drives = collect(ModelPolicy(variant, model, app.raster, app.trainer.channels_last), world,
                                        app.raster, list(app.data.train.seeds)[: a.scenes], cfg)
        s = time.perf_counter() - t0
        ended = sum(d.end is not None for d in drives)
        print(f"| {variant} | {len(metas)} | {ended} of {len(drives)} | {s:.0f} | {len(metas) / s:.1f} |", flush=True)


if __name__ == "__main__":
    main()
