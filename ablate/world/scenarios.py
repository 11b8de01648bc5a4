"""Seeded scenario specs: one builder per kind, mixed with a second kind and distractors. One module, past 300
lines, because the builders share one placement state (`Builder`: the map, the lanes taken, the gaps kept)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ablate.world.config import WorldConfig, check_kind
from ablate.world.geometry import Path, arc_points, points_in_polygon
from ablate.world.map import (
    Crosswalk,
    Road,
    RoadMap,
    StopLine,
    TrafficLight,
    add_road,
    connector,
    crosswalk_polygon,
)
from ablate.world.spec import EGO_ID, AgentSpec, ScenarioSpec

ROAD_HALF_M = 200.0  # every road runs this far either side of its scene's centre
EGO_LENGTH_M, EGO_WIDTH_M = 4.6, 1.9
YELLOW_S, ALL_RED_S = 4.0, 2.0
PED_SIZE_M = 0.6
KERB_M, MIN_WALK_M = 1.0, 5.0  # a sidewalk walk ends this far before a road it would cross; a shorter one is dropped
WAIT_PROB = 0.3  # share of stop-kind scenes whose ego is already at rest when the simulation starts


class Builder:
    def __init__(self, seed: int, cfg: WorldConfig, kind: str) -> None:
        self.rng = np.random.default_rng([seed, 0x0AB1A7E])
        self.cfg, self.seed, self.kind, self.mode = cfg, seed, kind, kind
        self.m = RoadMap()
        self.agents: list[AgentSpec] = []
        self.occupied: dict[tuple[int, ...], list[tuple[float, float]]] = {}
        self.width = float(self.rng.uniform(cfg.lane_width_m[0], cfg.lane_width_m[1]))
        self.speed = float(self.rng.uniform(cfg.speed_limit_mps[0], cfg.speed_limit_mps[1]))
        self.t_total = cfg.warmup_s + (cfg.past_frames - 1) * cfg.dt_s  # sim start to t = 0
        self.keep_clear: list[float] = []  # arc lengths on the main road where no distractor parks

    # ---- roads -------------------------------------------------------------------------
    def corridor(self, curve: bool, n_lanes: int = 1) -> None:
        pts = [np.array([-ROAD_HALF_M, 0.0]), np.array([0.0, 0.0])]
        ref = np.stack(pts)
        self.curve_s = None
        if curve:
            radius = float(self.rng.choice([25.0, 40.0, 60.0, 100.0]))
            angle = float(self.rng.uniform(np.pi / 4, 2 * np.pi / 3)) * self.rng.choice([-1.0, 1.0])
            arc = arc_points(np.zeros(2), 0.0, radius, angle)
            end, h = arc[-1], angle
            tail = end + np.outer(np.linspace(1.0, ROAD_HALF_M, 50), [np.cos(h), np.sin(h)])
            ref = np.concatenate([ref[:1], arc, tail])
            self.curve_s = ROAD_HALF_M
        else:
            ref = np.array([[-ROAD_HALF_M, 0.0], [ROAD_HALF_M, 0.0]])
        self.road = add_road(self.m, Path(ref), n_lanes, self.width, self.speed, [])
        self.ego_lane = n_lanes - 1
        self.route = self.road.chain(1, self.ego_lane)

    def junction(self, four_way: bool, n_main: int | None = None, n_cross: int = 1) -> None:
        """Main road west -> east through a junction at the origin; a crossing road (or a side road north)."""
        if n_main is None:
            n_main = 1 if not four_way else int(self.rng.choice([1, 2], p=[0.7, 0.3]))
        wm, wc = n_main * self.width, n_cross * self.width
        main_ref = Path(np.array([[-ROAD_HALF_M, 0.0], [ROAD_HALF_M, 0.0]]))
        self.road = add_road(self.m, main_ref, n_main, self.width, self.speed,
                             [ROAD_HALF_M - wc - 1, ROAD_HALF_M + wc + 1], junction_segments=(1,))
        cross_speed = float(self.rng.uniform(self.cfg.speed_limit_mps[0], self.cfg.speed_limit_mps[1]))  # its own speed limit
        if four_way:
            cross_ref = Path(np.array([[0.0, -ROAD_HALF_M], [0.0, ROAD_HALF_M]]))
            self.cross = add_road(self.m, cross_ref, n_cross, self.width, cross_speed,
                                  [ROAD_HALF_M - wm - 1, ROAD_HALF_M + wm + 1], junction_segments=(1,))
        else:
            side_ref = Path(np.array([[0.0, wm], [0.0, ROAD_HALF_M]]))
            self.cross = add_road(self.m, side_ref, n_cross, self.width, cross_speed, [])
        hx, hy = wc + 1.0, wm + (1.0 if four_way else 0.0)
        self.m.junctions.append(np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]))
        self.ego_lane = n_main - 1
        self.route = self.road.chain(1, self.ego_lane)
        self.keep_clear.append(ROAD_HALF_M)

    def approaches(self, road: Road) -> list:
        """Lanes that end at the junction: direction +1 segment 0, direction -1 the last segment."""
        last = len(road.cuts) - 2
        return [road.lanes[(1, i, 0)] for i in range(road.n_lanes)] + \
               [road.lanes[(-1, i, last)] for i in range(road.n_lanes)]

    def route_path(self) -> Path:
        return self.m.route_path(self.route)

    # ---- agents ------------------------------------------------------------------------
    def new_id(self) -> int:
        return len(self.agents) + 1

    def place_vehicle(self, route: list[int], s_now: float, v: float, factor: float | None = None,
                      **kw) -> AgentSpec | None:
        """A vehicle centred near s_now at t = 0 (at constant speed); refused if it overlaps another at the start."""
        s0 = s_now - v * self.t_total
        key = tuple(route)
        length = float(self.rng.uniform(4.2, 5.0))
        lo, hi = s0 - length / 2 - 4.0, s0 + length / 2 + 4.0 + v * 1.5
        if s0 < 5.0 or any(not (hi < a or lo > b) for a, b in self.occupied.get(key, [])):
            return None
        self.occupied.setdefault(key, []).append((lo, hi))
        f = factor if factor is not None else float(self.rng.uniform(0.6, 1.0))
        a = AgentSpec(self.new_id(), "vehicle", length, float(self.rng.uniform(1.8, 2.0)), route=route,
                      s0_m=s0, v0_mps=v, speed_factor=f, **kw)
        self.agents.append(a)
        return a

    def place_parked(self, ref: Path, s: float, d: float) -> AgentSpec:
        x, y, h = ref.pose(s, d)
        length, width = float(self.rng.uniform(4.2, 5.0)), float(self.rng.uniform(1.8, 2.0))
        flip = np.pi if self.rng.random() < 0.2 else 0.0
        a = AgentSpec(self.new_id(), "parked", length, width, pose=(float(x), float(y), float(h) + flip))
        self.agents.append(a)
        return a

    def place_pedestrian(self, path: Path, speed: float, crosswalk: int | None = None,
                         want: float | None = None) -> AgentSpec:
        a = AgentSpec(self.new_id(), "pedestrian", PED_SIZE_M, PED_SIZE_M, path=path, v0_mps=speed,
                      crosswalk=crosswalk, want_cross_at_s=want)
        self.agents.append(a)
        return a

    def ego_at(self, s_now: float, speed_factor: float | None = None) -> None:
        f = speed_factor if speed_factor is not None else float(self.rng.uniform(0.85, 1.0))
        v = self.speed * f * float(self.rng.uniform(0.6, 1.0)) if self.kind == "cruise" else self.speed * f
        self.ego = AgentSpec(EGO_ID, "vehicle", EGO_LENGTH_M, EGO_WIDTH_M, route=self.route,
                             s0_m=max(s_now - v * self.t_total, 5.0), v0_mps=v, speed_factor=f)
        self.s_now = s_now
        self.occupied[tuple(self.route)] = [(self.ego.s0_m - 6.0, self.ego.s0_m + 6.0 + v * 1.5)]

    def ego_waiting(self, s_centre: float) -> None:
        """The ego already at rest at `s_centre` when the simulation starts (queued, waiting at a line)."""
        self.ego.s0_m, self.ego.v0_mps = s_centre, 0.0
        self.s_now = s_centre
        self.occupied[tuple(self.route)] = [(s_centre - 4.0, s_centre + 4.0)]

    def waits(self) -> bool:
        return bool(self.rng.random() < WAIT_PROB)

    def lead_vehicle(self, mode: str, gap_range=(12.0, 35.0)) -> AgentSpec | None:
        gap = float(self.rng.uniform(*gap_range))
        s_lead = self.s_now + EGO_LENGTH_M + gap
        if mode == "stopped":
            return self.place_vehicle(self.route, s_lead, 0.0, factor=0.0)
        v = self.speed * float(self.rng.uniform(0.4, 0.8))
        brake = float(self.rng.uniform(-2.0, 1.5)) if mode == "braking" else None
        # slower than the ego, so the gap at the start of the simulation is larger than at t = 0
        return self.place_vehicle(self.route, s_lead, v, factor=v / self.speed, brake_at_s=brake,
                                  brake_decel_mps2=float(self.rng.uniform(2.0, 4.0)))

    def distractors(self) -> None:
        cfg, rng, road = self.cfg, self.rng, self.road
        n_v = int(rng.integers(cfg.distractor_vehicles[0], cfg.distractor_vehicles[1] + 1))
        chains = [road.chain(-1, i) for i in range(road.n_lanes)]
        chains += [road.chain(1, i) for i in range(road.n_lanes) if i != self.ego_lane]
        for _ in range(n_v * 3):
            if sum(a.type == "vehicle" for a in self.agents) >= n_v + 2 or not chains:
                break
            chain = chains[int(rng.integers(len(chains)))]
            length = self.m.route_path(chain).length
            v = self.speed * float(rng.uniform(0.6, 1.0))
            self.place_vehicle(chain, float(rng.uniform(60.0, length - 60.0)), v, factor=v / self.speed)
        ref, half = road.ref, road.half_width_m
        ex, ey, _ = self.route_path().pose(self.s_now)
        s_ego_ref = float(ref.project(np.array([[ex, ey]]))[0][0])
        n_p = int(rng.integers(cfg.distractor_parked[0], cfg.distractor_parked[1] + 1))
        for _ in range(n_p * 4):
            if n_p <= 0:
                break
            s = s_ego_ref + float(rng.uniform(-10.0, 45.0))
            if any(abs(s - k) < 10.0 for k in self.keep_clear):
                continue
            side = float(rng.choice([-1.0, 1.0]))
            self.place_parked(ref, s, side * (half + 0.4 + 1.0))
            self.keep_clear.append(s)
            n_p -= 1
        n_w = int(rng.integers(cfg.distractor_pedestrians[0], cfg.distractor_pedestrians[1] + 1))
        for _ in range(n_w):
            s = s_ego_ref + float(rng.uniform(-15.0, 45.0))
            d = float(rng.choice([-1.0, 1.0])) * (half + float(rng.uniform(2.8, 4.0)))
            walk = ref.slice(max(s - 40.0, 1.0), min(s + 40.0, ref.length - 1.0)).offset(d)
            if rng.random() < 0.5:
                walk = walk.reversed()
            s_on = float(walk.project(np.array(ref.pose(s, d)[0:2]))[0][0])
            kept = self.to_kerb(walk.slice(s_on, walk.length))
            speed = 0.0 if rng.random() < 0.3 else float(rng.uniform(0.8, 1.6))
            if kept is not None:
                self.place_pedestrian(kept, speed)

    def to_kerb(self, walk: Path) -> Path | None:
        """A sidewalk walk up to the kerb of the first road it would cross (a crossing road, a side road): only the
        pedestrians of a crosswalk step onto the road, so every other one stays off the expert's way. None: the
        walk starts on a road or reaches a kerb within its first metres."""
        s = np.arange(0.0, walk.length, 0.5)
        x, y, _ = walk.pose(s)
        on = np.zeros(len(s), dtype=bool)
        for poly in self.m.drivable_polygons():
            on |= points_in_polygon(np.stack([x, y], 1), poly)
        if not on.any():
            return walk
        end = float(s[int(np.argmax(on))]) - KERB_M
        return walk.slice(0.0, end) if end >= MIN_WALK_M else None

    def finish(self) -> ScenarioSpec:
        return ScenarioSpec(self.seed, self.kind, self.mode, self.m, self.ego, self.agents, self.s_now)


# ---- one builder per kind ---------------------------------------------------------------
def _cruise(b: Builder) -> None:
    b.corridor(curve=b.rng.random() < b.cfg.mix_prob, n_lanes=int(b.rng.choice([1, 2], p=[0.6, 0.4])))
    b.ego_at(float(b.rng.uniform(150.0, 190.0)))
    b.mode = "free"


def _curve(b: Builder) -> None:
    b.corridor(curve=True)
    ahead = float(b.rng.uniform(-15.0, 35.0))
    b.ego_at(ROAD_HALF_M - ahead)
    b.mode = "left" if b.route_path().kappa(ROAD_HALF_M + 5.0) > 0 else "right"


def _lead(b: Builder) -> None:
    b.corridor(curve=b.rng.random() < b.cfg.mix_prob)
    b.ego_at(float(b.rng.uniform(120.0, 170.0)))
    b.mode = str(b.rng.choice(["steady", "braking", "stopped"]))
    lead = b.lead_vehicle(b.mode)
    if lead is not None and b.mode == "stopped" and b.waits():
        b.ego_waiting(lead.s0_m - lead.length_m / 2 - float(b.rng.uniform(2.2, 4.0)) - EGO_LENGTH_M / 2)


def _light_phases(mode: str, rng: np.random.Generator) -> list[tuple[float, str]]:
    if mode == "red":
        t_red = -float(rng.uniform(4.0, 25.0))
        return [(-1e9, "green"), (t_red - YELLOW_S, "yellow"), (t_red, "red"), (float(rng.uniform(0.5, 20.0)), "green")]
    if mode == "green":
        t_y = float(rng.uniform(6.0, 30.0))
        return [(-1e9, "red"), (-float(rng.uniform(3.0, 30.0)), "green"), (t_y, "yellow"), (t_y + YELLOW_S, "red")]
    t_y = -float(rng.uniform(0.0, 2.5)) if mode == "yellow" else float(rng.uniform(0.2, 2.5))
    return [(-1e9, "green"), (t_y, "yellow"), (t_y + YELLOW_S, "red"), (t_y + YELLOW_S + float(rng.uniform(12.0, 30.0)), "green")]


def _complement(phases: list[tuple[float, str]]) -> list[tuple[float, str]]:
    """The crossing direction: green only inside the other's red, with all-red clearance and its own yellow."""
    out: list[tuple[float, str]] = [(-1e9, "red")]
    for k, (t0, st) in enumerate(phases):
        if st != "red":
            continue
        t1 = phases[k + 1][0] if k + 1 < len(phases) else 1e9
        g0, y0 = t0 + ALL_RED_S, t1 - ALL_RED_S - YELLOW_S
        if y0 > g0:
            out += [(g0, "green"), (y0, "yellow"), (t1 - ALL_RED_S, "red")]
    return out


def _junction_ego(b: Builder, d_range=(6.0, 45.0)) -> float:
    approach = b.m.lanes[b.route[0]]
    s_line = approach.path.length - 0.3
    b.ego_at(s_line - float(b.rng.uniform(*d_range)) - EGO_LENGTH_M / 2)
    return s_line


def _traffic_light(b: Builder) -> None:
    b.junction(four_way=True)
    b.mode = str(b.rng.choice(["red", "yellow", "green", "turning_red"]))
    phases = _light_phases(b.mode, b.rng)
    for road, ph in ((b.road, phases), (b.cross, _complement(phases))):
        lanes = b.approaches(road)
        light = TrafficLight(b.m.new_id(), [l.id for l in lanes], ph)
        b.m.lights[light.id] = light
        for lane in lanes:
            b.m.stop_lines.append(StopLine(b.m.new_id(), lane.id, lane.path.length - 0.3, light_id=light.id))
    s_line = _junction_ego(b)
    if b.mode == "red" and b.waits():
        b.ego_waiting(s_line - b.cfg.expert.stop_line_gap_m - EGO_LENGTH_M / 2 - float(b.rng.uniform(0.0, 3.0)))
    elif b.rng.random() < b.cfg.mix_prob:
        b.lead_vehicle("steady", gap_range=(8.0, max(s_line - b.s_now - 10.0, 9.0)))
    for _ in range(int(b.rng.integers(1, 4))):
        chain = b.cross.chain(int(b.rng.choice([-1, 1])), 0)
        entry = b.m.lanes[chain[0]].path.length
        v = b.speed * float(b.rng.uniform(0.0, 0.9))
        b.place_vehicle(chain, entry - float(b.rng.uniform(4.0, 60.0)), v, factor=float(b.rng.uniform(0.6, 1.0)))


def _stop_sign(b: Builder) -> None:
    b.junction(four_way=True)
    for road in (b.road, b.cross):
        for lane in b.approaches(road):
            b.m.stop_lines.append(StopLine(b.m.new_id(), lane.id, lane.path.length - 0.3, stop_sign=True))
    s_line = _junction_ego(b, d_range=(-4.0, 40.0))
    b.mode = "all_way"
    if b.waits():
        b.ego_waiting(s_line - float(b.rng.uniform(3.0, 12.0)) - EGO_LENGTH_M / 2)
        b.ego.v0_mps = float(b.rng.uniform(0.0, 4.0))
        b.mode = "stop_and_go"
    if b.rng.random() < b.cfg.mix_prob:
        b.lead_vehicle("steady", gap_range=(8.0, 20.0))


def _crosswalk(b: Builder) -> None:
    b.corridor(curve=False)
    s_now = float(b.rng.uniform(140.0, 170.0))
    b.ego_at(s_now)
    s_cw = s_now + EGO_LENGTH_M / 2 + float(b.rng.uniform(8.0, 40.0)) + 1.5
    half = b.road.half_width_m
    cw = Crosswalk(b.m.new_id(), crosswalk_polygon(b.road.ref, s_cw, half), list(b.m.lanes))
    b.m.crosswalks.append(cw)
    b.keep_clear.append(s_cw)
    b.mode = str(b.rng.choice(["crossing", "waiting", "none"], p=[0.5, 0.25, 0.25]))
    if b.mode != "none":
        side = float(b.rng.choice([-1.0, 1.0]))
        x0, y0, _ = b.road.ref.pose(s_cw, side * (half + 1.2))
        x1, y1, _ = b.road.ref.pose(s_cw, -side * (half + 3.0))
        want = float(b.rng.uniform(-4.0, 1.5)) if b.mode == "crossing" else None
        ped = b.place_pedestrian(Path(np.array([[x0, y0], [x1, y1]])), float(b.rng.uniform(1.1, 1.6)), cw.id, want)
        if b.mode == "crossing" and b.waits():
            ped.want_cross_at_s = -b.t_total - float(b.rng.uniform(0.0, 1.0))  # already on its way
            b.ego_waiting(s_cw - 1.5 - b.cfg.expert.stop_line_gap_m - EGO_LENGTH_M / 2 - float(b.rng.uniform(0.0, 2.0)))
            return
    if b.rng.random() < b.cfg.mix_prob:
        b.lead_vehicle("steady", gap_range=(8.0, max(s_cw - s_now - 8.0, 9.0)))


def _parked(b: Builder) -> None:
    b.corridor(curve=False)
    b.ego_at(float(b.rng.uniform(140.0, 170.0)))
    s = b.s_now + float(b.rng.uniform(10.0, 35.0))
    lane_d = -(b.road.n_lanes - 0.5) * b.width
    for _ in range(int(b.rng.integers(1, 4))):
        intrusion = float(b.rng.uniform(0.4, 2.2))
        width = 1.9
        b.place_parked(b.road.ref, s, lane_d - b.width / 2 + intrusion - width / 2)
        b.keep_clear.append(s)
        s += float(b.rng.uniform(9.0, 20.0))
    b.mode = "pinch"


def _unprotected_turn(b: Builder) -> None:
    b.junction(four_way=False)
    approach = b.m.lanes[b.route[0]]
    side_out = b.cross.lanes[(1, 0, 0)]
    turn = connector(b.m, approach, side_out, b.speed)
    b.route = [approach.id, turn.id, side_out.id]
    s_end = _junction_ego(b, d_range=(2.0, 35.0))
    b.mode = "left_turn"
    if b.waits():
        b.ego_waiting(s_end - EGO_LENGTH_M / 2 - float(b.rng.uniform(0.5, 4.0)))
    chain = b.road.chain(-1, 0)
    entry = b.m.lanes[chain[0]].path.length
    s = entry - float(b.rng.uniform(-10.0, 30.0))
    for _ in range(int(b.rng.integers(1, 5))):
        v = b.speed * float(b.rng.uniform(0.7, 1.0))
        b.place_vehicle(chain, s, v, factor=v / b.speed)
        s -= float(b.rng.uniform(15.0, 80.0))


BUILDERS: dict[str, Callable[[Builder], None]] = {
    "cruise": _cruise,
    "curve": _curve,
    "lead_vehicle": _lead,
    "traffic_light": _traffic_light,
    "stop_sign": _stop_sign,
    "crosswalk": _crosswalk,
    "parked_cars": _parked,
    "unprotected_turn": _unprotected_turn,
}


def build_spec(seed: int, cfg: WorldConfig, kind: str | None = None) -> ScenarioSpec:
    if kind is None:
        rng = np.random.default_rng([seed, 0x5EED])
        kind = cfg.kinds[int(rng.integers(len(cfg.kinds)))]
    b = Builder(seed, cfg, check_kind(kind))
    BUILDERS[kind](b)
    b.distractors()
    spec = b.finish()
    p = cfg.perturb
    if p.prob > 0 and b.rng.random() < p.prob:
        spec.perturb = (float(b.rng.uniform(-p.lateral_m, p.lateral_m)), float(b.rng.uniform(-p.heading_rad, p.heading_rad)))
    return spec
