"""What the training set teaches an ego that has stopped: its samples whose whole past (world.past_frames) is at rest,
by scenario kind and mode, and how many of them move off within the future's horizon. A policy that has stopped in
closed loop sees such a past; where the training set almost never goes on from one, it learns to stay. Last, the share
of decision samples (data.decision_weight).

    python benchmarks/stopped.py [--split train] [--rest-mps 0.3] [--moved-m 1.0] [overrides ...]

The split's cache is read (built first where it is missing, as ablate-train would); the overrides are ablate-train's
(data=, world.*); `recipe=departures` counts the training set that mines its seeds' departures from rest.
"""

from __future__ import annotations

import argparse
import collections
import json

import numpy as np


def main() -> None:
    from ablate.data.cache import REST_MPS, SET_OFF_M

    p = argparse.ArgumentParser()
    p.add_argument("--split", default="train", choices=("train", "val", "test"))
    p.add_argument("--rest-mps", type=float, default=REST_MPS, help="at rest: every past frame slower than this")
    p.add_argument("--moved-m", type=float, default=SET_OFF_M, help="went on: this far ahead at the future's last step")
    p.add_argument("overrides", nargs="*")
    a = p.parse_args()

    from ablate.config import load
    from ablate.data.config import SAMPLE_KINDS
    from ablate.data.sources import build_split

    app = load(a.overrides)
    folder = build_split(app.world, app.raster, app.data, a.split)
    past, future = np.load(folder / "ego_past.npy"), np.load(folder / "ego_future.npy")  # (n, frames, [x, y, yaw, v])
    kinds = np.load(folder / "kind.npy")
    with open(folder / "meta.jsonl") as f:
        modes = [json.loads(line)["mode"] for line in f]
    still = past[:, :, 3].max(axis=1) < a.rest_mps
    went = future[:, -1, 0] > a.moved_m
    counts: dict[tuple[str, str], list[int]] = collections.defaultdict(lambda: [0, 0])
    for i in np.flatnonzero(still):
        c = counts[(SAMPLE_KINDS[kinds[i]], modes[i])]
        c[0] += 1
        c[1] += int(went[i])
    horizon = future.shape[1] * app.world.dt_s
    print(f"{a.split} split, {len(past)} samples: {int(still.sum())} with the ego at rest over its whole past "
          f"({past.shape[1]} frames, {(past.shape[1] - 1) * app.world.dt_s:.1f} s, every frame < {a.rest_mps:g} m/s); "
          f"went on: more than {a.moved_m:g} m ahead {horizon:.1f} s later\n")
    print("| kind | mode | at rest | went on | share |")
    print("|---|---|---|---|---|")
    for (kind, mode), (n, g) in sorted(counts.items(), key=lambda kv: -kv[1][0]):
        print(f"| {kind} | {mode} | {n} | {g} | {g / n:.2f} |")
    n, g = int(still.sum()), int((still & went).sum())
    print(f"| all | | {n} | {g} | {g / max(n, 1):.2f} |")
    from ablate.data.batches import decision_weights
    from ablate.data.dataset import DrivingDataset

    decisions = decision_weights(DrivingDataset(folder), app.world.dt_s, 2.0)
    share = 0.0 if decisions is None else float((decisions > 1).double().mean())
    print(f"\ndecision samples (the expert's plan departs from constant velocity by more than 1 m, what "
          f"data.decision_weight draws more often): {share:.3f} of the {len(past)}")


if __name__ == "__main__":
    main()
