"""The ego expert's lateral control: a reference offset from its route that nudges around parked cars it has room
to pass, and a Frenet-frame controller (feed-forward of the route and the reference, plus PD) within the
curvature and curvature-rate bounds."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ablate.world.config import ExpertConfig
from ablate.world.geometry import box_corners
from ablate.world.map import RoadMap
from ablate.world.spec import AgentSpec
from ablate.world.vehicle import Vehicle


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10 - 15 * x + 6 * x * x)


class Bump(NamedTuple):
    """One nudge of the reference offset, in arc length along the ego's route: it ramps up from `ramp_start` to
    `plateau_start`, holds `offset` metres to `plateau_end`, and ramps down to `ramp_end`."""

    ramp_start: float
    plateau_start: float
    plateau_end: float
    ramp_end: float
    id: int  # the parked car it passes
    offset: float


class Nudges:
    """The reference lateral offset d_ref(s) of the ego: the largest of its bumps."""

    def __init__(self, bumps: list[Bump]) -> None:
        self.bumps = bumps
        self.ids = {b.id for b in bumps}

    def d_ref(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference lateral offset and its first two derivatives w.r.t. arc length."""
        s = np.asarray(s, dtype=np.float64)
        out = np.zeros((3,) + s.shape)
        if not self.bumps:
            return out[0], out[1], out[2]
        for r0, lo, hi, r1, _, need in self.bumps:
            up, down = (s - r0) / (lo - r0), (r1 - s) / (r1 - hi)
            prof = np.minimum(smoothstep(up), smoothstep(down)) * need
            h = 1e-2
            p1 = np.minimum(smoothstep(up + h / (lo - r0)), smoothstep(down - h / (r1 - hi))) * need
            p_1 = np.minimum(smoothstep(up - h / (lo - r0)), smoothstep(down + h / (r1 - hi))) * need
            take = prof > out[0]
            out[0] = np.where(take, prof, out[0])
            out[1] = np.where(take, (p1 - p_1) / (2 * h), out[1])
            out[2] = np.where(take, (p1 - 2 * prof + p_1) / h**2, out[2])
        return out[0], out[1], out[2]

    def near(self, lo: float, hi: float) -> list[int]:
        """The parked cars whose bump overlaps the arc-length interval [lo, hi] (causes of the nudge)."""
        return [b.id for b in self.bumps if b.ramp_start < hi and b.ramp_end > lo]


def plan_nudges(ego: Vehicle, agents: list[AgentSpec], m: RoadMap, e: ExpertConfig) -> Nudges:
    """A bump around every parked car in the ego's way that it has room to pass (else it stays an obstacle and
    the expert stops behind it)."""
    lane_w = m.lanes[ego.spec.route[0]].width_m
    allowed = lane_w / 2 + max(0.0, lane_w / 2 - 1.05 - 0.3) - ego.W / 2  # keeps clear of oncoming cars
    bumps: list[Bump] = []
    for j in ego.candidates:
        a = agents[j]
        if a.type != "parked":
            continue
        c = box_corners(*a.fixed_pose, a.length_m, a.width_m)
        s_c, d_c = ego.path.project(c)
        if d_c.max() < -(ego.W / 2 + e.nudge_clearance_m) or d_c.min() > 0:
            continue
        need = d_c.max() + e.nudge_clearance_m + ego.W / 2
        if need > allowed:
            continue
        ramp = max(16.0, 2.5 * ego.spec.v0_mps)  # shorter ramps outran the lateral control: the ego clipped parked cars
        lo, hi = s_c.min() - ego.L / 2 - 1.0, s_c.max() + ego.L / 2 + 1.0
        bumps.append(Bump(lo - ramp, lo, hi, hi + ramp, a.id, need))
    return Nudges(bumps)


class Lateral:
    """The ego's lateral state in its route's Frenet frame: offset d, heading error psi, commanded curvature."""

    def __init__(self, nudges: Nudges, cfg: ExpertConfig) -> None:
        self.nudges, self.cfg = nudges, cfg
        self.d, self.psi, self.kappa_cmd = 0.0, 0.0, 0.0

    def steer(self, ego: Vehicle, dist: float, dt: float) -> None:
        """Move the ego `dist` metres: feed-forward of the route and d_ref, plus PD on offset and heading."""
        kp = ego.path.at(ego.path.curvature, ego.s)
        d_r, d_r1, d_r2 = (float(x) for x in self.nudges.d_ref(ego.s))
        k1, k2 = 0.04, 0.32  # natural frequency 0.2 / m, damping 0.8
        cmd = kp + d_r2 + k1 * (d_r - self.d) + k2 * (math.atan(d_r1) - self.psi)
        self.move(ego, dist, self.bounded(cmd, dt))

    def bounded(self, kappa: float, dt: float) -> float:
        """A wanted curvature within the bounds: its magnitude, then its rate of change over dt."""
        e = self.cfg
        cmd = float(np.clip(kappa, -e.curvature_max_1pm, e.curvature_max_1pm))
        rate = e.curvature_rate_max_1pms * dt
        return float(np.clip(cmd, self.kappa_cmd - rate, self.kappa_cmd + rate))

    def move(self, ego: Vehicle, dist: float, kappa: float) -> None:
        """Drive `dist` metres at curvature `kappa` (already within the bounds), in the route's Frenet frame."""
        self.kappa_cmd = kappa
        kp = ego.path.at(ego.path.curvature, ego.s)
        denom = max(1 - kp * self.d, 0.2)
        ego.s += dist * math.cos(self.psi) / denom
        self.d += dist * math.sin(self.psi)
        self.psi += dist * (self.kappa_cmd - kp * math.cos(self.psi) / denom)
