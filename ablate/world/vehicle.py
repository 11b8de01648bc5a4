"""The vehicle model every driver shares: the Intelligent Driver Model (Treiber et al. 2000), one term per
obstacle, and the runtime of one lane-following vehicle (its path, speed envelope, stop lines, crosswalks)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ablate.world.config import ExpertConfig
from ablate.world.map import RoadMap, StopLine
from ablate.world.spec import AgentSpec


class Term(NamedTuple):
    """One constraint on a driver's acceleration: the IDM term's value and what produces it (a cause)."""

    accel: float  # m/s^2
    kind: str  # vehicle, parked_car, pedestrian, traffic_light, stop_sign, oncoming_vehicle
    id: int  # the object's (or light's, or line's) id


class Extent(NamedTuple):
    """An object's box along a vehicle's path: arc length and lateral offset, each as an interval."""

    s_lo: float
    s_hi: float
    d_lo: float
    d_hi: float


class Span(NamedTuple):
    """A crosswalk on a vehicle's path: where it enters and leaves it (arc length), and its id."""

    s_in: float
    s_out: float
    id: int


def idm(cfg: ExpertConfig, v: float, v0: float, gap: float, v_lead: float, s0: float) -> float:
    s_star = s0 + max(0.0, v * cfg.headway_s + v * (v - v_lead) / (2 * math.sqrt(cfg.accel_max_mps2 * cfg.decel_comfort_mps2)))
    return cfg.accel_max_mps2 * (1 - (v / v0) ** 4 - (s_star / max(gap, 0.05)) ** 2)


class Vehicle:
    """Runtime of one lane-following vehicle."""

    def __init__(self, spec: AgentSpec, m: RoadMap, cfg: ExpertConfig) -> None:
        self.spec, self.cfg = spec, cfg
        self.path = m.route_path(spec.route)
        self.L, self.W = spec.length_m, spec.width_m
        lengths = [m.lanes[i].path.length for i in spec.route]
        starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        self.lane_of = lambda s: spec.route[int(np.searchsorted(starts, s, side="right") - 1)]
        self.lane_start = {lid: float(st) for lid, st in zip(spec.route, starts)}
        self.static: dict[int, Extent] = {}  # parked cars this vehicle may meet: their extent along its path
        self.lane_ids = set(spec.route)
        # desired-speed envelope: lane limit x factor, curve speed, reachable with comfortable braking
        lane_idx = np.clip(np.searchsorted(starts, self.path.s, side="right") - 1, 0, len(lengths) - 1)
        limit = np.array([m.lanes[i].speed_limit_mps for i in spec.route])[lane_idx] * spec.speed_factor
        kappa = np.convolve(np.abs(self.path.curvature), np.ones(7) / 7, mode="same")
        v_lim = np.minimum(limit, np.sqrt(cfg.lateral_accel_max_mps2 / np.maximum(kappa, 1e-6)))
        v_lim[-1] = 0.0  # the road ends: stop there
        b = cfg.decel_comfort_mps2
        q = np.minimum.accumulate((v_lim**2 + 2 * b * self.path.s)[::-1])[::-1] - 2 * b * self.path.s
        self.v_env = np.sqrt(np.maximum(q, 0.0))
        self.stops: list[tuple[float, StopLine]] = []  # (arc length of the line on this path, the line)
        for line in m.stop_lines:
            if line.lane_id in self.lane_ids:
                k = spec.route.index(line.lane_id)
                self.stops.append((float(starts[k] + line.s_m), line))
        self.crosswalks: list[Span] = []
        for cw in m.crosswalks:
            if self.lane_ids & set(cw.lane_ids):
                s_c, d_c = self.path.project(cw.polygon)
                if np.abs(d_c).min() < 15.0:
                    self.crosswalks.append(Span(float(s_c.min()), float(s_c.max()), cw.id))
        self.s, self.v, self.a = spec.s0_m, spec.v0_mps, 0.0
        self.d = 0.0
        self.stop_wait: dict[int, float] = {}
        self.done_signs: set[int] = set()
        self.go_on_yellow: set[int] = set()
        self.candidates: list[int] = []  # indices into the agent list that may block this vehicle

    @property
    def front(self) -> float:
        return self.s + self.L / 2

    def desired_speed(self) -> float:
        return max(self.path.at(self.v_env, self.s), 0.1)

    def stop_line_terms(self, t: float, lights, v0: float) -> list[Term]:
        cfg, out = self.cfg, []
        for s_line, line in self.stops:
            g = s_line - self.front
            if g < -0.5 or g > 90.0:
                continue
            if line.light_id is not None:
                state = lights[line.light_id].state(t)
                if state == "green" or line.id in self.go_on_yellow:
                    continue
                if state == "yellow" and self.v**2 / (2 * max(g, 0.1)) > cfg.decel_comfort_mps2:
                    self.go_on_yellow.add(line.id)  # cannot stop comfortably: clear the junction
                    continue
                if g < -0.05:
                    continue
                out.append(Term(idm(cfg, self.v, v0, g, 0.0, cfg.stop_line_gap_m), "traffic_light", line.light_id))
            elif line.stop_sign and line.id not in self.done_signs:
                if self.v < 0.1 and g < 4.0:
                    self.stop_wait[line.id] = self.stop_wait.get(line.id, 0.0) + 1.0  # steps at rest before the line
                out.append(Term(idm(cfg, self.v, v0, g, 0.0, cfg.stop_line_gap_m), "stop_sign", line.id))
        return out

    def crosswalk_state(self, s_in: float, s_out: float) -> str:
        """'passed', 'committed' (on it, or cannot stop comfortably before it) or 'free'."""
        if self.s - self.L / 2 > s_out:
            return "passed"
        g = s_in - self.front
        if g < 0.5 or self.v**2 / (2 * self.cfg.decel_comfort_mps2) > g - 1.0:
            return "committed"
        return "free"


def time_to_cover(dist: float, v: float, a: float, v_cap: float) -> float:
    if dist <= 0:
        return 0.0
    v_cap = max(v_cap, 0.5)
    v = min(v, v_cap)
    t_acc = (v_cap - v) / a
    d_acc = (v + v_cap) / 2 * t_acc
    if d_acc >= dist:
        return (-v + math.sqrt(v * v + 2 * a * dist)) / a
    return t_acc + (dist - d_acc) / v_cap
