"""A simple planner as a reference: IDM along the route, the baseline closed-loop benchmarks report beside learned
planners (nuPlan's IDM planner), judged by the same rules.

It sees what a perception stack would give it and nothing of the expert's decisions: the route and its speed
envelope (limits and curves), every agent's pose, the lights' states. Each step it takes one IDM acceleration
against the nearest obstacle in its corridor ahead — an agent whose centre lies within the lane's half width plus
its own half width of the route, a red light's stop line (a yellow one where it can still stop comfortably), a stop
sign's line until it has stood at it — and plans along the route at that acceleration, back to its centre line. It neither
nudges around a parked car nor looks at cross traffic: what it fails is what such a baseline fails.
"""

from __future__ import annotations

import numpy as np

from ablate.drive.rollout import Drive
from ablate.raster.render import to_ego_frame
from ablate.world.map import LIGHT_STATES
from ablate.world.vehicle import idm

LOOKAHEAD_M = 90.0  # obstacles further along the route than this are ignored
RETURN_S = 1.0  # the plan's offset from the centre line decays with this time constant (a plan on the line at once
# would ask the tracker for a jump it can only overshoot)
STOPPED_MPS, SIGN_REACH_M = 0.1, 4.0  # a stop at a sign: standing, the front this close to its line


class IDMPlanner:
    name = "idm"

    def __init__(self) -> None:
        self._signs_done: dict[Drive, set[int]] = {}  # per live drive: the stop signs it has stood at

    def plan(self, drives: list[Drive]) -> list[np.ndarray | None]:
        self._signs_done = {d: self._signs_done.get(d, set()) for d in drives}
        return [self._plan(d) for d in drives]

    def _plan(self, d: Drive) -> np.ndarray:
        ego, e, step = d.ego, d.cfg.expert, d.step
        pose = d.tracks[0, step]
        s_now, d_now = ego.path.project(pose[None, :2])
        s, v = float(s_now[0]), float(pose[3])
        front = s + ego.L / 2
        v0 = ego.desired_speed()
        gaps: list[tuple[float, float, float]] = []  # (gap, the obstacle's speed along the route, the IDM s0)
        others = d.tracks[1:, step]
        if len(others):
            s_o, d_o = ego.path.project(others[:, :2])
            half = d.m.lanes[d.spec.ego.route[0]].width_m / 2 + d.result.dims[1:, 1] / 2
            gap = s_o - front - d.result.dims[1:, 0] / 2
            ahead = (np.abs(d_o) < half) & (gap > -ego.L) & (gap < LOOKAHEAD_M)
            along = others[:, 3] * np.cos(others[:, 2] - ego.path.pose(s_o)[2])
            gaps += [(float(g), max(float(u), 0.0), e.min_gap_m) for g, u in zip(gap[ahead], along[ahead])]
        done = self._signs_done[d]
        rows = {lid: k for k, lid in enumerate(d.result.light_ids)}
        for s_line, line in ego.stops:
            g = s_line - front
            if g < -0.5 or g > LOOKAHEAD_M:
                continue
            if line.light_id is not None:
                state = LIGHT_STATES[int(d.light_states[rows[line.light_id], step])]
                stoppable = v**2 / (2 * max(g, 0.1)) <= e.decel_comfort_mps2
                if state == "red" or (state == "yellow" and stoppable):
                    gaps.append((g, 0.0, e.stop_line_gap_m))
            elif line.stop_sign and line.id not in done:
                if v < STOPPED_MPS and g < SIGN_REACH_M:
                    done.add(line.id)
                else:
                    gaps.append((g, 0.0, e.stop_line_gap_m))
        a = e.accel_max_mps2 * (1 - (v / v0) ** 4) if not gaps else min(idm(e, v, v0, g, u, s0) for g, u, s0 in gaps)
        a = min(max(a, -e.decel_max_mps2), e.accel_max_mps2)
        K = d.cfg.future_steps
        t = d.dt * np.arange(1, K + 1)
        speed = np.maximum(v + a * t, 0.0)
        dist = np.concatenate([[0.0], np.cumsum((speed[:-1] + speed[1:]) / 2 * d.dt)])[:K] + (v + speed[0]) / 2 * d.dt
        x, y, h = ego.path.pose(s + dist, float(d_now[0]) * np.exp(-t / RETURN_S))  # back to the centre line smoothly
        return to_ego_frame(pose, np.stack([x, y, h, speed], 1))[:, :2]
