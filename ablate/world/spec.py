"""What a scene is made of before it is simulated: the map, the agents' initial states, their intents.

All randomness lives in building a spec; simulation is deterministic. A counterfactual is a
modified spec simulated again, so the expert re-plans and the causes follow.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace

import numpy as np

from ablate.world.geometry import Path
from ablate.world.map import RoadMap, TrafficLight

EGO_ID = 0
AGENT_TYPES = ("vehicle", "parked", "pedestrian")


@dataclass(eq=False)
class AgentSpec:
    id: int
    type: str  # one of AGENT_TYPES
    length_m: float
    width_m: float
    route: list[int] = field(default_factory=list)  # lane ids, vehicles only
    path: Path | None = None  # pedestrians (their walk) and parked cars (a stub)
    s0_m: float = 0.0  # arc length at the start of the simulation
    v0_mps: float = 0.0
    speed_factor: float = 1.0  # desired speed = factor x speed limit (vehicles)
    d_m: float = 0.0  # lateral offset from the path (parked cars)
    pose: tuple[float, float, float] | None = None  # parked cars: fixed (x, y, yaw)
    brake_at_s: float | None = None  # scripted braking (a lead vehicle), absolute time
    brake_decel_mps2: float = 3.0
    crosswalk: int | None = None  # pedestrians: the crosswalk they mean to cross
    want_cross_at_s: float | None = None  # None: never crosses (stands or walks the sidewalk)

    @property
    def fixed_pose(self) -> tuple[float, float, float]:
        """A parked car's (x, y, yaw)."""
        if self.pose is None:
            raise ValueError(f"agent {self.id} ({self.type}) has no fixed pose: only parked cars have one")
        return self.pose

    @property
    def walk(self) -> Path:
        """A pedestrian's (or a parked car's) path."""
        if self.path is None:
            raise ValueError(f"agent {self.id} ({self.type}) has no path of its own: vehicles follow their route")
        return self.path


@dataclass(eq=False)
class ScenarioSpec:
    seed: int
    kind: str
    mode: str  # the kind's variation ("red", "braking", "nudge", ...)
    map: RoadMap
    ego: AgentSpec
    agents: list[AgentSpec]
    ego_route_s_now_m: float = 0.0  # where on its route the ego was meant to be at t = 0 (a guide)
    perturb: tuple[float, float] = (0.0, 0.0)  # lateral m, heading rad, applied at t = 0

    def agent(self, agent_id: int) -> AgentSpec:
        for a in self.agents:
            if a.id == agent_id:
                return a
        raise KeyError(agent_id)

    def without(self, remove: list[int | str]) -> ScenarioSpec:
        drop_types = {"vehicles": {"vehicle", "parked"}, "parked": {"parked"}, "pedestrians": {"pedestrian"}}
        ids = {r for r in remove if isinstance(r, (int, np.integer))}
        types: set[str] = set()
        for r in remove:
            if isinstance(r, str):
                if r not in drop_types:
                    raise ValueError(f"cannot remove {r!r}; give object ids or one of {', '.join(drop_types)}")
                types |= drop_types[r]
        known = {a.id for a in self.agents}
        if ids - known:
            raise ValueError(f"no object with id {sorted(ids - known)} in this scene; ids: {sorted(known)}")
        agents = [a for a in self.agents if a.id not in ids and a.type not in types]
        return replace(self, agents=agents)

    def with_light(self, state: str, ego_lanes: set[int]) -> ScenarioSpec:
        """Every light on the ego's route held at `state`; the conflicting lights held red."""
        if state not in ("green", "red"):
            raise ValueError(f"light must be 'green' or 'red', got {state!r}")
        m = copy.copy(self.map)
        m.lights = {}
        for lid, light in self.map.lights.items():
            on_route = bool(set(light.lane_ids) & ego_lanes)
            st = state if on_route else ("red" if state == "green" else light.phases[0][1])
            phases = [(-1e9, st)] if on_route or state == "green" else light.phases
            m.lights[lid] = TrafficLight(light.id, light.lane_ids, phases)
        return replace(self, map=m)
