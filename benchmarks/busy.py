"""A busy scene for benchmarks: a 4-way junction of two 2+2-lane roads with every turn (~36 lanes), ~30 agents."""

from __future__ import annotations

import numpy as np

from ablate.world import Scene, WorldConfig
from ablate.world.map import connector
from ablate.world.scenarios import Builder
from ablate.world.sim import simulate


def busy_scene(cfg: WorldConfig, duration_s: float = 10.0, seed: int = 7) -> Scene:
    b = Builder(seed, cfg, "traffic_light")
    b.junction(four_way=True, n_main=2, n_cross=2)
    roads = (b.road, b.cross)
    exits = {  # (road, direction) -> lanes leaving the junction, inner lane first
        (r, d): [roads[r].lanes[(d, i, 2 if d > 0 else 0)] for i in range(2)] for r in (0, 1) for d in (1, -1)
    }
    for r, road in enumerate(roads):
        for d in (1, -1):
            inner, outer = (road.lanes[(d, i, 0 if d > 0 else 2)] for i in range(2))
            other = 1 - r
            left = (other, d if r == 0 else -d)  # a left turn from an eastbound lane heads north
            right = (other, -left[1])
            for lane in (inner, outer):
                connector(b.m, lane, exits[left][0], b.speed * 0.5)
            connector(b.m, outer, exits[right][1], b.speed * 0.5)
    b.ego_at(b.m.lanes[b.route[0]].path.length - 30.0)
    rng = np.random.default_rng(seed)
    for road in roads:
        for d in (1, -1):
            for i in range(2):
                chain = road.chain(d, i)
                length = b.m.route_path(chain).length
                for s in rng.uniform(120.0, length - 60.0, size=4):
                    b.place_vehicle(chain, float(s), b.speed * 0.8, factor=0.8)
    b.cfg.distractor_pedestrians[:] = [8, 8]
    b.cfg.distractor_parked[:] = [3, 3]
    b.distractors()
    spec = b.finish()
    return Scene(spec, cfg, simulate(spec, cfg, duration_s), spec_now(cfg), duration_s)


def spec_now(cfg: WorldConfig) -> int:
    return int(round((cfg.warmup_s + (cfg.past_frames - 1) * cfg.dt_s) / cfg.dt_s))
