"""Deterministic simulation of a spec: IDM drivers with stop targets, walking pedestrians, the expert.

Every vehicle runs the same driver model (the Intelligent Driver Model of Treiber et al. 2000,
with one IDM term per obstacle and the minimum taken). The ego's expert adds lateral control
(route following, nudges around parked cars, recovery from a perturbed pose), yielding at
unprotected turns, and records which term bound its plan at every step: the causes.

The vehicle model and IDM are in `vehicle.py`, the ego's lateral control in `lateral.py`; this module holds the
scene's run: set-up (who may meet whom, where turns conflict), the constraint terms that produce the causes
(leaders, stop lines, crosswalks, yields), the decision, and the step. It stays one module, past 300 lines,
because those terms read and write one per-step state (the vehicles, the pedestrians' phases, the lights).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from ablate.world.config import WorldConfig
from ablate.world.geometry import Path, box_corners
from ablate.world.lateral import Lateral, plan_nudges
from ablate.world.map import LIGHT_STATES
from ablate.world.spec import AgentSpec, ScenarioSpec
from ablate.world.vehicle import Extent, Term, Vehicle, idm, time_to_cover

MATERIAL_MPS2 = 0.3  # a constraint is a cause when it lowers the free-road acceleration by this much


@dataclass
class SimResult:
    times: np.ndarray  # (T,) seconds, 0 at the current frame
    now: int  # index of t = 0
    ids: np.ndarray  # (N,) agent ids, the ego (0) first
    types: list[str]
    dims: np.ndarray  # (N, 2) length, width
    tracks: np.ndarray  # (N, T, 4) x, y, yaw, speed
    light_ids: list[int]
    light_states: np.ndarray  # (L, T) index into LIGHT_STATES
    binding: list[list[tuple[str, int]]] | None  # per step: what bound the expert's decision (None: unknown, a log)
    route: Path
    ego_s: np.ndarray  # (T,) arc length of the ego on its route


class EgoControl(Protocol):
    """What drives the ego in closed loop: from its pose (x, y, yaw, v), the acceleration and curvature it wants
    for the next step; the world bounds both as it bounds the expert's (acceleration, jerk, curvature, its rate)."""

    def command(self, pose: np.ndarray, v: float) -> tuple[float, float]: ...


class Conflict(NamedTuple):
    """Where the ego's turning path crosses another vehicle's path: an arc-length interval on each."""

    agent: int  # index into the agent list
    ego_in: float
    ego_out: float
    other_in: float
    other_out: float


class Sim:
    """One scene's run: every agent's state, stepped by `_tick`; the ego's decision records its causes."""

    def __init__(self, spec: ScenarioSpec, cfg: WorldConfig, t_end: float) -> None:
        self.spec, self.cfg, self.ecfg = spec, cfg, cfg.expert
        self.m = spec.map
        self.dt = cfg.dt_s
        t0 = -(cfg.warmup_s + (cfg.past_frames - 1) * cfg.dt_s)
        n = int(round((t_end - t0) / self.dt)) + 1
        self.times = t0 + self.dt * np.arange(n)
        self.now = int(round(-t0 / self.dt))
        self.agents: list[AgentSpec] = [spec.ego] + list(spec.agents)
        self.vehicles: dict[int, Vehicle] = {}
        for k, a in enumerate(self.agents):
            if a.type == "vehicle":
                self.vehicles[k] = Vehicle(a, self.m, self.ecfg)
        self.ego = self.vehicles[0]
        self._conflict_cache: dict[tuple[int, int], bool] = {}
        self.ped_s = {k: 0.0 for k, a in enumerate(self.agents) if a.type == "pedestrian"}
        self.ped_crossing: dict[int, str] = {
            k: "wait" for k, a in enumerate(self.agents) if a.type == "pedestrian" and a.crosswalk is not None
        }
        self._find_candidates()
        self.nudges = plan_nudges(self.ego, self.agents, self.m, self.ecfg)
        self._find_yield_conflicts()
        self.lateral = Lateral(self.nudges, self.ecfg)  # the ego's offset, heading error and curvature command

    # ---- set-up ------------------------------------------------------------------------
    def _lane_conflict(self, a: int, b: int) -> bool:
        """Whether two lanes come close enough for their vehicles to meet (crossing or sharing an end)."""
        key, cache = (min(a, b), max(a, b)), self._conflict_cache
        if key not in cache:
            la, lb = self.m.lanes[a], self.m.lanes[b]
            pa, pb = la.path.xy[::4], lb.path.xy[::4]
            if (np.maximum(pa.min(0), pb.min(0)) > np.minimum(pa.max(0), pb.max(0)) + 3.0).any():
                cache[key] = False
            else:
                d2 = ((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1).min()
                cache[key] = bool(d2 < (0.25 * (la.width_m + lb.width_m) + 0.5) ** 2)
        return cache[key]

    def _find_candidates(self) -> None:
        for i, vi in self.vehicles.items():
            for j, aj in enumerate(self.agents):
                if j == i:
                    continue
                if aj.type == "vehicle":
                    rj = set(aj.route)
                    if vi.lane_ids & rj or any(self._lane_conflict(x, y) for x in vi.lane_ids for y in rj):
                        vi.candidates.append(j)
                elif aj.type == "parked":
                    s_c, d_c = vi.path.project(box_corners(*aj.fixed_pose, aj.length_m, aj.width_m))
                    if np.abs(d_c).min() < vi.W / 2 + 2.0 and 0.0 < s_c.min() < vi.path.length - 1.0:
                        vi.candidates.append(j)
                        vi.static[j] = Extent(float(s_c.min()), float(s_c.max()), float(d_c.min()), float(d_c.max()))
                elif aj.crosswalk is not None and any(c == aj.crosswalk for _, _, c in vi.crosswalks):
                    vi.candidates.append(j)

    def _find_yield_conflicts(self) -> None:
        """Where the ego's turning path crosses other vehicles' paths: intervals on both paths."""
        ego = self.ego
        self.conflicts: list[Conflict] = []
        turns = [lid for lid in ego.spec.route if self.m.lanes[lid].in_junction and
                 abs(self.m.lanes[lid].path.heading[-1] - self.m.lanes[lid].path.heading[0]) > 0.5]
        if not turns:
            return
        on_turn = np.zeros(len(ego.path.s), dtype=bool)
        for lid in turns:
            s0 = ego.lane_start[lid]
            on_turn |= (ego.path.s >= s0) & (ego.path.s <= s0 + self.m.lanes[lid].path.length)
        idx = np.nonzero(on_turn)[0][::2]
        for j in ego.candidates:
            if j not in self.vehicles:
                continue
            vj = self.vehicles[j]
            if vj.lane_ids & ego.lane_ids:
                continue
            pe, pj = ego.path.xy[idx], vj.path.xy[::2]
            near = ((pe[:, None, :] - pj[None, :, :]) ** 2).sum(-1) < ((ego.W + vj.W) / 2 + 0.5) ** 2
            if not near.any():
                continue
            ie, ij = np.nonzero(near)
            self.conflicts.append(Conflict(j, float(ego.path.s[idx[ie.min()]]), float(ego.path.s[idx[ie.max()]]),
                                           float(vj.path.s[2 * ij.min()]), float(vj.path.s[2 * ij.max()])))

    # ---- one step ----------------------------------------------------------------------
    def _poses(self, t: float) -> np.ndarray:
        """Current (x, y, yaw, v) of every agent."""
        out = np.zeros((len(self.agents), 4))
        for k, a in enumerate(self.agents):
            if k in self.vehicles:
                v = self.vehicles[k]
                d = self.lateral.d if k == 0 else v.d
                x, y, h = v.path.pose_at(v.s, d)
                out[k] = (x, y, h + (self.lateral.psi if k == 0 else 0.0), v.v)
            elif a.type == "parked":
                out[k] = (*a.fixed_pose, 0.0)
            else:
                s = self.ped_s[k]
                x, y, h = a.walk.pose_at(s)
                moving = a.v0_mps if (a.crosswalk is None or self.ped_crossing.get(k) == "cross") else 0.0
                out[k] = (x, y, h, moving if s < a.walk.length else 0.0)
        return out

    def _leader_terms(self, i: int, poses: np.ndarray) -> list[Term]:
        """One IDM term per object in this vehicle's corridor ahead (the ego's corridor follows d_ref)."""
        vi = self.vehicles[i]
        here = poses[i, :2]
        found: list[tuple[int, float]] = []  # (agent index, gap to its nearest point in the corridor)
        project: list[int] = []
        half = vi.W / 2 + 0.3
        c, sn = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        for j in vi.candidates:
            dx, dy = poses[j, 0] - here[0], poses[j, 1] - here[1]
            ahead = dx * c + dy * sn
            if ahead < -8.0 or ahead > 75.0 or abs(dy * c - dx * sn) > 40.0:
                continue  # behind, beyond the 70 m window, or far to the side
            vj = self.vehicles.get(j)
            if vj is not None and vj.lane_of(vj.s) in vi.lane_start:
                lane = vj.lane_of(vj.s)  # on a lane of this vehicle's route: arc lengths line up
                s_on = vi.lane_start[lane] + vj.s - vj.lane_start[lane]
                d_own = float(self.nudges.d_ref(s_on)[0]) if i == 0 else vi.d
                if s_on > vi.s and abs(vj.d - d_own) < half + vj.W / 2:
                    found.append((j, s_on - vj.L / 2 - vi.front))
            elif j in vi.static:
                s_lo, s_hi, d_lo, d_hi = vi.static[j]
                d_span = self.nudges.d_ref(np.array([s_lo, s_hi]))[0] if i == 0 else np.array([vi.d, vi.d])
                if s_hi > vi.front - 0.5 and (d_lo < d_span + half).all() and (d_hi > d_span - half).all():
                    found.append((j, s_lo - vi.front))
            else:
                project.append(j)
        if project:
            found += self._project_candidates(i, project, poses)
        out = []
        v0 = vi.desired_speed()
        heading = vi.path.at(vi.path.heading, vi.s)
        for j, gap in found:
            v_lead = max(0.0, poses[j, 3] * math.cos(poses[j, 2] - heading))
            a = idm(self.ecfg, vi.v, v0, gap, v_lead, self.ecfg.min_gap_m)
            kind = {"vehicle": "vehicle", "parked": "parked_car", "pedestrian": "pedestrian"}[self.agents[j].type]
            out.append(Term(a, kind, self.agents[j].id))
        return out

    def _project_candidates(self, i: int, js: list[int], poses: np.ndarray) -> list[tuple[int, float]]:
        """Objects off this vehicle's lanes (crossing traffic, pedestrians): project their box corners."""
        vi = self.vehicles[i]
        lo = int(np.searchsorted(vi.path.s, vi.s - 5.0))
        hi = int(np.searchsorted(vi.path.s, vi.s + 70.0)) + 1
        window = Path.__new__(Path)  # a view of the path ahead at 1 m spacing, for projection only
        window.xy, window.s = vi.path.xy[lo:hi:2], vi.path.s[lo:hi:2]
        if len(window.s) < 2:
            return []
        corners = box_corners(poses[js, 0], poses[js, 1], poses[js, 2],
                              [self.agents[j].length_m for j in js], [self.agents[j].width_m for j in js])
        s_p, d_p = window.project(corners.reshape(-1, 2))
        s_p, d_p = s_p.reshape(len(js), 4), d_p.reshape(len(js), 4)
        d_own = self.nudges.d_ref(s_p)[0] if i == 0 else vi.d
        inside = (np.abs(d_p - d_own) < vi.W / 2 + 0.3) & (s_p > vi.front - 0.5)
        return [(j, float(s_p[k][inside[k]].min()) - vi.front) for k, j in enumerate(js) if inside[k].any()]

    def _crosswalk_terms(self, i: int, t: float, v0: float) -> list[Term]:
        vi, out = self.vehicles[i], []
        for s_in, s_out, cw in vi.crosswalks:
            if vi.crosswalk_state(s_in, s_out) != "free":
                continue
            for k, st in self.ped_crossing.items():
                a = self.agents[k]
                if a.crosswalk != cw:
                    continue
                entering = st == "wait" and a.want_cross_at_s is not None and t >= a.want_cross_at_s
                if st == "cross" or entering:
                    acc = idm(self.ecfg, vi.v, v0, s_in - vi.front, 0.0, self.ecfg.stop_line_gap_m)
                    out.append(Term(acc, "pedestrian", a.id))
        return out

    def _yield_terms(self, poses: np.ndarray, v0: float) -> list[Term]:
        ego, out = self.ego, []
        for j, e_in, e_out, o_in, o_out in self.conflicts:
            if ego.front + ego.v**2 / (2 * self.ecfg.decel_max_mps2) > e_in:
                return []  # committed: it can no longer stop before the conflict (creeping up to it, it still can)
            vj = self.vehicles[j]
            if vj.s - vj.L / 2 > o_out:
                continue
            t_arr = max(0.0, o_in - vj.front) / max(vj.v, vj.desired_speed(), 0.5)
            v_cap = ego.path.at(ego.v_env, e_in)
            t_clear = time_to_cover(e_out - (ego.s - ego.L / 2), ego.v, 1.0, v_cap)
            if t_arr < t_clear + self.ecfg.yield_margin_s:
                a = idm(self.ecfg, ego.v, v0, e_in - ego.front, 0.0, self.ecfg.stop_line_gap_m)
                out.append(Term(a, "oncoming_vehicle", self.agents[j].id))
        return out

    def _decide(self, i: int, t: float, poses: np.ndarray) -> tuple[float, list[tuple[str, int]]]:
        vi, e = self.vehicles[i], self.ecfg
        v0 = vi.desired_speed()
        a_free = e.accel_max_mps2 * (1 - (vi.v / v0) ** 4)
        terms = self._leader_terms(i, poses) + vi.stop_line_terms(t, self.m.lights, v0)
        terms += self._crosswalk_terms(i, t, v0)
        if i == 0:
            terms += self._yield_terms(poses, v0)
        for line_id, waited in list(vi.stop_wait.items()):
            if waited * self.dt >= e.stop_sign_wait_s:
                vi.done_signs.add(line_id)
        a = min([a_free] + [x.accel for x in terms])
        if vi.spec.brake_at_s is not None and t >= vi.spec.brake_at_s:
            a = min(a, -vi.spec.brake_decel_mps2)
        bound = [(k, oid) for acc, k, oid in terms if acc < a_free - MATERIAL_MPS2 and acc <= a + MATERIAL_MPS2]
        return self._bounded(vi, a), bound

    def _bounded(self, vi: Vehicle, a: float) -> float:
        """A wanted acceleration within the driver model's bounds: jerk-limited except in an emergency."""
        e, step = self.ecfg, self.ecfg.jerk_max_mps3 * self.dt
        a_cmd = min(max(a, vi.a - step), vi.a + step)
        if a < vi.a - step and a < -e.decel_comfort_mps2:
            a_cmd = a  # emergencies are not jerk-limited
        return min(max(a_cmd, -e.decel_max_mps2), e.accel_max_mps2)

    def _advance(self, vi: Vehicle, a: float) -> float:
        v_new = vi.v + a * self.dt
        if v_new < 0:
            dist = vi.v**2 / (2 * max(-a, 1e-6))
            v_new = 0.0
        else:
            dist = (vi.v + v_new) / 2 * self.dt
        vi.a = (v_new - vi.v) / self.dt
        vi.v = v_new
        return dist

    def run(self, past: Sim | None = None) -> SimResult:
        """Simulate every step. With `past` (a fresh Sim of the original spec), the steps up to t = 0 copy
        that run's state for every agent both share: a counterfactual keeps the history as it happened and
        differs from t = 0 on, when the expert re-plans."""
        T, n = len(self.times), len(self.agents)
        tracks = np.zeros((n, T, 4))
        self.lateral.d = float(self.nudges.d_ref(self.ego.s)[0])
        if past is not None:
            past.lateral.d = float(past.nudges.d_ref(past.ego.s)[0])
        lights = list(self.m.lights.values())
        light_states = np.zeros((len(lights), T), dtype=np.int8)
        binding: list[list[tuple[str, int]]] = []
        ego_s = np.zeros(T)
        for step, t in enumerate(self.times):
            if past is not None and step <= self.now:
                self._copy_state(past)
                past._tick(step, t)
            tracks[:, step], ego_s[step], bound = self._tick(step, t)
            for k, light in enumerate(lights):
                light_states[k, step] = LIGHT_STATES.index(light.state(t))
            binding.append(bound)
        ids = np.array([a.id for a in self.agents])
        dims = np.array([[a.length_m, a.width_m] for a in self.agents])
        res = SimResult(self.times, self.now, ids, [a.type for a in self.agents], dims, tracks,
                        [l.id for l in lights], light_states, binding, self.ego.path, ego_s)
        if self.spec.perturb != (0.0, 0.0):
            smooth_past(res, self.spec.perturb, self.cfg.past_frames)
        return res

    def _tick(self, step: int, t: float) -> tuple[np.ndarray, float, list[tuple[str, int]]]:
        """One step: the poses and ego arc length at `step`, what bound the ego; then everyone moves."""
        poses, ego_s = self._observe(step, t)
        return poses, ego_s, self._move(t, poses)

    def _observe(self, step: int, t: float) -> tuple[np.ndarray, float]:
        """Every agent's pose at `step` and the ego's arc length (the perturbation lands at t = 0)."""
        if step == self.now and self.spec.perturb != (0.0, 0.0):
            self.lateral.d += self.spec.perturb[0]
            self.lateral.psi += self.spec.perturb[1]
        return self._poses(t), self.ego.s

    def _move(self, t: float, poses: np.ndarray, ego: EgoControl | None = None) -> list[tuple[str, int]]:
        """Everyone decides on `poses` and moves one step; -> what bound the expert's decision for the ego.
        `ego`, where given, drives the ego instead of the expert (closed loop): the expert still decides, so the
        world knows what would bind it, but the ego moves by the control's acceleration and curvature."""
        self._update_pedestrians(t)
        decisions = {i: self._decide(i, t, poses) for i in self.vehicles}
        bound = list(decisions[0][1])
        lo, hi = self.ego.s - 1.0, self.ego.s + self.ego.v * self.dt + 1.0
        bound += [("parked_car", i) for i in self.nudges.near(lo, hi)]
        for i, (a, _) in decisions.items():
            if i == 0 and ego is not None:
                a_want, kappa_want = ego.command(poses[0], self.ego.v)
                dist = self._advance(self.ego, self._bounded(self.ego, a_want))
                self.lateral.move(self.ego, dist, self.lateral.bounded(kappa_want, self.dt))
                continue
            dist = self._advance(self.vehicles[i], a)
            if i == 0:
                self.lateral.steer(self.ego, dist, self.dt)
            else:
                self.vehicles[i].s += dist
        return bound

    def _copy_state(self, src: Sim) -> None:
        """Take over `src`'s dynamic state for the agents both have (matched by id)."""
        index = {a.id: k for k, a in enumerate(src.agents)}
        for k, vi in self.vehicles.items():
            sv = src.vehicles[index[self.agents[k].id]]
            vi.s, vi.v, vi.a, vi.d = sv.s, sv.v, sv.a, sv.d
            vi.stop_wait, vi.done_signs, vi.go_on_yellow = dict(sv.stop_wait), set(sv.done_signs), set(sv.go_on_yellow)
        for k in self.ped_s:
            j = index[self.agents[k].id]
            self.ped_s[k] = src.ped_s[j]
            if k in self.ped_crossing:
                self.ped_crossing[k] = src.ped_crossing[j]
        self.lateral.d, self.lateral.psi, self.lateral.kappa_cmd = src.lateral.d, src.lateral.psi, src.lateral.kappa_cmd

    def _update_pedestrians(self, t: float) -> None:
        for k in self.ped_s:
            a = self.agents[k]
            if a.crosswalk is None:
                self.ped_s[k] = min(self.ped_s[k] + a.v0_mps * self.dt, a.walk.length)
                continue
            st = self.ped_crossing[k]
            if st == "wait" and a.want_cross_at_s is not None and t >= a.want_cross_at_s:
                blocked = False
                for vi in self.vehicles.values():
                    for s_in, s_out, cw in vi.crosswalks:
                        if cw == a.crosswalk and vi.crosswalk_state(s_in, s_out) == "committed":
                            blocked = True
                if not blocked:
                    self.ped_crossing[k] = st = "cross"
            if st == "cross":
                self.ped_s[k] = min(self.ped_s[k] + a.v0_mps * self.dt, a.walk.length)
                if self.ped_s[k] >= a.walk.length:
                    self.ped_crossing[k] = "done"


def smooth_past(res: SimResult, perturb: tuple[float, float], past: int) -> None:
    """Blend the perturbation into the past poses so the history leads smoothly to the perturbed pose."""
    dd, dpsi = perturb
    for k in range(1, past):
        step = res.now - k
        w = ((past - k) / past) ** 2
        x, y, yaw, v = res.tracks[0, step]
        h = yaw
        res.tracks[0, step] = (x - math.sin(h) * dd * w, y + math.cos(h) * dd * w, yaw + dpsi * w, v)


def simulate(spec: ScenarioSpec, cfg: WorldConfig, duration_s: float = 0.0,
             past: ScenarioSpec | None = None) -> SimResult:
    """Simulate from the warm-up to `duration_s` past t = 0 plus the horizon; with `past`, the history up to
    t = 0 is that spec's (see `Sim.run`)."""
    t_end = duration_s + cfg.horizon_s
    return Sim(spec, cfg, t_end).run(Sim(past, cfg, t_end) if past is not None else None)
