"""A simulated scene seen from one frame: the ego's past and future, the other agents, the causes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ablate.world.config import WorldConfig
from ablate.world.geometry import box_corners, strip_polygon
from ablate.world.map import RoadMap, light_strip, stop_line_polygon, stop_sign_position
from ablate.world.scenarios import build_spec
from ablate.world.sim import SimResult, simulate
from ablate.world.spec import ScenarioSpec

CAUSE_KINDS = ("road", "vehicle", "parked_car", "pedestrian", "traffic_light", "stop_sign", "oncoming_vehicle")
MAX_EPISODE_S = 10.0  # roads run 200 m past the scene centre; a longer drive would reach their end


@dataclass(frozen=True, eq=False)
class Cause:
    """What determined the expert's plan: a kind, the object's id, its footprint (world polygons)."""

    kind: str
    object_id: int
    polygons: tuple[np.ndarray, ...]


class Scene:
    def __init__(self, spec: ScenarioSpec, cfg: WorldConfig, sim: SimResult, index: int, duration_s: float) -> None:
        self.spec, self.cfg, self.sim, self.index, self.duration_s = spec, cfg, sim, index, duration_s

    # ---- identity ----------------------------------------------------------------------
    @property
    def seed(self) -> int:
        return self.spec.seed

    @property
    def kind(self) -> str:
        return self.spec.kind

    @property
    def mode(self) -> str:
        return self.spec.mode

    @property
    def map(self) -> RoadMap:
        return self.spec.map

    @property
    def time_s(self) -> float:
        return float(self.sim.times[self.index])

    @property
    def frames(self) -> range:
        """Indices that have a full past and a full future: the samples of an episode."""
        return range(self.sim.now, len(self.sim.times) - self.cfg.future_steps)

    def at(self, index: int) -> Scene:
        if index not in self.frames:
            raise ValueError(f"frame {index} has no full past and future; valid: {self.frames.start}..{self.frames.stop - 1}")
        return Scene(self.spec, self.cfg, self.sim, index, self.duration_s)

    # ---- trajectories (world frame) ----------------------------------------------------
    @property
    def ego_pose(self) -> np.ndarray:
        return self.sim.tracks[0, self.index]

    @property
    def ego_dims(self) -> np.ndarray:
        return self.sim.dims[0]

    @property
    def ego_past(self) -> np.ndarray:
        """(P, 4) x, y, yaw, speed; the oldest first, the current frame last."""
        return self.sim.tracks[0, self.index - self.cfg.past_frames + 1 : self.index + 1]

    @property
    def ego_future(self) -> np.ndarray:
        """(K, 4) the expert's plan: poses at k = 1..K."""
        return self.sim.tracks[0, self.index + 1 : self.index + 1 + self.cfg.future_steps]

    def agent_tracks(self, first: int, last: int) -> np.ndarray:
        """(N, last - first, 4) every other agent's poses over frames [first, last)."""
        return self.sim.tracks[1:, first:last]

    @property
    def agent_ids(self) -> np.ndarray:
        return self.sim.ids[1:]

    @property
    def agent_types(self) -> list[str]:
        return self.sim.types[1:]

    @property
    def agent_dims(self) -> np.ndarray:
        return self.sim.dims[1:]

    def light_state(self, light_id: int, index: int) -> int:
        return int(self.sim.light_states[self.sim.light_ids.index(light_id), index])

    # ---- causes ------------------------------------------------------------------------
    @property
    def causes_known(self) -> bool:
        """False for a driving log (ablate/womd/): its driver's reasons are not recorded."""
        return self.sim.binding is not None

    @property
    def causes(self) -> list[Cause]:
        """What bound the expert's decisions over its plan (steps now .. now + K - 1); none where unknown."""
        if self.sim.binding is None:
            return []
        seen: dict[tuple[str, int], None] = {}
        for step in range(self.index, min(self.index + self.cfg.future_steps, len(self.sim.binding))):  # a drive may end early
            for key in self.sim.binding[step]:
                seen.setdefault(key, None)
        causes = [Cause(k, oid, self.footprint(k, oid)) for k, oid in seen]
        return causes or [Cause("road", -1, (self._route_ahead(),))]

    def footprint(self, kind: str, oid: int) -> tuple[np.ndarray, ...]:
        if kind in ("vehicle", "parked_car", "pedestrian", "oncoming_vehicle"):
            k = int(np.nonzero(self.sim.ids == oid)[0][0])
            x, y, yaw, _ = self.sim.tracks[k, self.index]
            return (box_corners(x, y, yaw, *self.sim.dims[k]),)
        route = set(self.spec.ego.route)
        if kind == "traffic_light":
            return tuple(light_strip(self.map, l) for l in self.map.stop_lines
                         if l.light_id == oid and l.lane_id in route)
        line = next(l for l in self.map.stop_lines if l.id == oid)
        sx, sy = stop_sign_position(self.map, line)
        sign = np.array([[sx - 0.6, sy - 0.6], [sx + 0.6, sy - 0.6], [sx + 0.6, sy + 0.6], [sx - 0.6, sy + 0.6]])
        return (stop_line_polygon(self.map, line, depth_m=2.0), sign)

    def _route_ahead(self) -> np.ndarray:
        s = self.sim.ego_s
        lane_w = self.map.lanes[self.spec.ego.route[0]].width_m
        end = s[self.index + self.cfg.future_steps] + self.ego_dims[0] / 2 + 2.0
        return strip_polygon(self.sim.route, lane_w, s[self.index] - self.ego_dims[0] / 2, end)

    # ---- counterfactuals ---------------------------------------------------------------
    def counterfactual(self, remove: list[int | str] | tuple = (), light: str | None = None,
                       keep_past: bool = True) -> Scene:
        """The same scene re-simulated without some objects ('vehicles', 'parked', 'pedestrians' or ids)
        and/or with the ego's lights held 'green' or 'red'. The expert re-plans; the causes follow.

        `keep_past`: every remaining agent's history up to t = 0 is the one that happened, so the rendered
        inputs differ only in the changed element; False re-simulates the whole drive from the warm-up."""
        spec = self.spec.without(list(remove))
        if light is not None:
            spec = spec.with_light(light, set(self.spec.ego.route))
        sim = simulate(spec, self.cfg, self.duration_s, past=self.spec if keep_past else None)
        return Scene(spec, self.cfg, sim, self.index, self.duration_s)


def generate(seed: int, cfg: WorldConfig, kind: str | None = None) -> Scene:
    """The scene of `seed` at its current frame t = 0. `kind` forces a scenario kind."""
    spec = build_spec(int(seed), cfg, kind)
    return Scene(spec, cfg, simulate(spec, cfg), _now(cfg), 0.0)


def episode(seed: int, cfg: WorldConfig, duration_s: float, kind: str | None = None) -> Scene:
    """A drive of `duration_s` seconds: iterate `scene.frames` with `scene.at(i)` for consecutive samples."""
    if not 0 < duration_s <= MAX_EPISODE_S:
        raise ValueError(f"episode duration must lie in (0, {MAX_EPISODE_S}] s, got {duration_s}")
    spec = build_spec(int(seed), cfg, kind)
    return Scene(spec, cfg, simulate(spec, cfg, duration_s), _now(cfg), duration_s)


def _now(cfg: WorldConfig) -> int:
    return int(round((cfg.warmup_s + (cfg.past_frames - 1) * cfg.dt_s) / cfg.dt_s))
