"""A WOMD `Scenario` as one of our scenes: the same map objects and tracks the procedural world produces, so the
same renderer draws the same 17 channels (the channel spec stays the one place that defines them).

- **Time.** WOMD steps at 10 Hz with the current step 1 s in (`current_time_index`); our frames are `world.dt_s`
  apart, `past_frames` up to the current one and `future_steps` after it. Each track is resampled at our frames
  (position, speed and heading linearly, the heading the short way round); a resampled state is valid where both
  WOMD states around it are.
- **Who.** The ego is `sdc_track_index`, its logged future the plan to imitate (a log's "expert"). Vehicles and
  cyclists are vehicles, pedestrians pedestrians; other objects are dropped. An agent's invalid frames (missing
  steps, an agent that appears late or leaves early) are put far outside every view, so nothing is drawn for them.
  A scenario whose ego is invalid at any of our frames is skipped.
- **Map.** Lane centres become lanes (WOMD gives no widths: `LANE_WIDTH_M`), their speed limit from mph; road lines
  and road edges are drawn as the lanes' boundaries; a stop sign becomes a stop line on each lane it controls, where
  its position projects; a signal becomes a light on its lane with a stop line at its stop point, its states per
  frame from `dynamic_map_states` (unknown: not drawn); crosswalks stay crosswalks. Speed bumps and driveways have
  no channel: they are counted and dropped.
- **Route.** The lanes the ego's logged track runs along, current frame to the last, in order (each frame's nearest
  lane whose heading agrees within `ROUTE_HEADING_RAD`), their centre lines joined; where no lane fits, the ego's
  own logged track is the route.
- **Causes** are unknown in a log: the scene says so (`SimResult.binding` is None), never a made-up cause.

Everything dropped or repaired is counted in `Counts`, per reason.
"""

from __future__ import annotations

import hashlib
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ablate.data.config import LOG_KIND
from ablate.world.config import WorldConfig
from ablate.world.geometry import Path
from ablate.world.map import LIGHT_STATES, Crosswalk, Lane, RoadMap, StopLine, TrafficLight
from ablate.world.scene import Scene
from ablate.world.sim import SimResult
from ablate.world.spec import EGO_ID, AgentSpec, ScenarioSpec

MPH = 0.44704
LANE_WIDTH_M = 3.7
FAR_M = 1.0e6  # an invalid frame's box is put this far away: outside every view
ROUTE_HEADING_RAD = 0.8
ROUTE_REACH_M = 3.0  # a frame of the ego's track belongs to a lane whose centre line passes this close
TYPES = {1: "vehicle", 2: "pedestrian", 3: "vehicle"}  # WOMD Track.ObjectType -> ours (cyclists drive)
SIGNAL = {1: "red", 2: "yellow", 3: "green", 4: "red", 5: "yellow", 6: "green", 7: "red", 8: "yellow"}  # 0: unknown
UNKNOWN_LIGHT = -1  # a frame whose signal state is unknown: no light state is drawn


def scene_id(scenario_id: str) -> int:
    """A scenario's id as the 63-bit integer a cache keeps in `seed` (what paired runs match samples on)."""
    return int.from_bytes(hashlib.sha256(scenario_id.encode()).digest()[:8], "little") >> 1


@dataclass
class Counts:
    """What a conversion dropped or repaired, per reason (over every scenario converted with it)."""

    n: Counter = field(default_factory=Counter)

    def add(self, reason: str, k: int = 1) -> None:
        if k:
            self.n[reason] += k

    def lines(self) -> list[str]:
        return [f"{reason}: {k}" for reason, k in sorted(self.n.items())]


def _states(track) -> dict[str, np.ndarray]:
    s = track.states
    return {"x": np.array([o.center_x for o in s]), "y": np.array([o.center_y for o in s]),
            "h": np.array([o.heading for o in s]), "v": np.hypot([o.velocity_x for o in s], [o.velocity_y for o in s]),
            "L": np.array([o.length for o in s]), "W": np.array([o.width for o in s]),
            "valid": np.array([o.valid for o in s], dtype=bool)}


def resample(st: dict[str, np.ndarray], t_src: np.ndarray, t_dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(poses (n, 4) x, y, yaw, speed at t_dst; valid (n,)): linear between the WOMD states around each time."""
    i = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 2)
    f = np.clip((t_dst - t_src[i]) / np.maximum(t_src[i + 1] - t_src[i], 1e-9), 0.0, 1.0)
    valid = (st["valid"][i] | (f > 1 - 1e-6)) & (st["valid"][i + 1] | (f < 1e-6))
    lerp = lambda a: a[i] + f * (a[i + 1] - a[i])
    turn = (st["h"][i + 1] - st["h"][i] + np.pi) % (2 * np.pi) - np.pi
    poses = np.stack([lerp(st["x"]), lerp(st["y"]), st["h"][i] + f * turn, lerp(st["v"])], 1)
    return poses, valid


def _dims(st: dict[str, np.ndarray], at: int) -> tuple[float, float]:
    k = at if st["valid"][at] else int(np.argmax(st["valid"]))
    return float(st["L"][k]), float(st["W"][k])


def to_scene(s, world: WorldConfig, counts: Counts | None = None, future_s: float = 0.0) -> Scene | None:
    """The scenario as a Scene at its current frame, or None (counted) where it cannot be one. `future_s`: keep at
    least this much of the log after the current frame (log replay drives that far; a sample needs `future_steps`)."""
    counts = counts if counts is not None else Counts()
    P, dt = world.past_frames, world.dt_s
    K = max(world.future_steps, int(round(future_s / dt)))
    t_src = np.asarray(s.timestamps_seconds, dtype=np.float64)
    now_src = s.current_time_index
    if len(t_src) < 2 or not 0 <= now_src < len(t_src) or not 0 <= s.sdc_track_index < len(s.tracks):
        counts.add("scenario without a current step or an ego track")
        return None
    t_now = float(t_src[now_src])
    times = dt * (np.arange(P + K) - (P - 1))  # 0 at the current frame, like the world's
    if t_now + times[0] < t_src[0] - 1e-6 or t_now + times[-1] > t_src[-1] + 1e-6:
        counts.add("scenario shorter than past_frames and the future asked for at world.dt_s")
        return None
    ego_st = _states(s.tracks[s.sdc_track_index])
    ego, ego_ok = resample(ego_st, t_src, t_now + times)
    if not ego_st["valid"][now_src] or not ego_ok.all():
        counts.add("ego track invalid at the current step or within the frames")
        return None
    m, light_ids, light_states = _map(s, t_src, t_now + times, counts)
    ids, types, dims, tracks = [EGO_ID], ["vehicle"], [_dims(ego_st, now_src)], [ego]
    agents: list[AgentSpec] = []
    for k, tr in enumerate(s.tracks):
        if k == s.sdc_track_index:
            continue
        kind = TYPES.get(tr.object_type)
        if kind is None:
            counts.add("tracks of another object type dropped")
            continue
        st = _states(tr)
        poses, ok = resample(st, t_src, t_now + times)
        if not ok.any():
            counts.add("tracks with no valid frame dropped")
            continue
        counts.add("agents invalid at some frame (missing steps, appearing late, leaving early)", int(not ok.all()))
        counts.add("agent frames invalid", int((~ok).sum()))
        poses[~ok, :2] = FAR_M
        L, W = _dims(st, now_src)
        ids.append(int(tr.id) + 1)  # 0 is the ego's
        types.append(kind)
        dims.append((L, W))
        tracks.append(poses)
        agents.append(AgentSpec(int(tr.id) + 1, kind, L, W))
    route_ids, route = _route(m, ego, P - 1, counts)
    s_ego = route.project(ego[:, :2])[0]
    sim = SimResult(times, P - 1, np.array(ids), types, np.array(dims, dtype=np.float64), np.stack(tracks), light_ids,
                    light_states, None, route, s_ego)  # binding None: the causes are unknown
    ego_spec = AgentSpec(EGO_ID, "vehicle", *dims[0], route=route_ids)
    seed = scene_id(s.scenario_id)
    spec = ScenarioSpec(seed, LOG_KIND, "log", m, ego_spec, agents, float(s_ego[P - 1]))
    return Scene(spec, world, sim, P - 1, 0.0)


def _map(s, t_src: np.ndarray, t_dst: np.ndarray, counts: Counts) -> tuple[RoadMap, list[int], np.ndarray]:
    m = RoadMap()
    m._next_id = max([int(f.id) for f in s.map_features], default=0) + 1  # our own ids never meet WOMD's
    signs = []
    for f in s.map_features:
        which = f.WhichOneof("feature_data")
        if which == "lane":
            xy = np.array([(p.x, p.y) for p in f.lane.polyline])
            if len(xy) < 2 or np.ptp(xy, 0).max() < 1e-3:
                counts.add("lanes with fewer than two distinct points dropped")
                continue
            speed = f.lane.speed_limit_mph * MPH
            counts.add("lanes without a speed limit", int(speed <= 0))
            m.lanes[int(f.id)] = Lane(int(f.id), Path(xy), LANE_WIDTH_M, speed, [int(i) for i in f.lane.exit_lanes],
                                      in_junction=bool(f.lane.interpolating))
        elif which in ("road_line", "road_edge"):
            line = getattr(f, which).polyline
            if len(line) >= 2:
                m.lines.append(np.array([(p.x, p.y) for p in line]))
        elif which == "crosswalk" and len(f.crosswalk.polygon) >= 3:
            m.crosswalks.append(Crosswalk(int(f.id), np.array([(p.x, p.y) for p in f.crosswalk.polygon]), []))
        elif which == "stop_sign":
            signs.append(f.stop_sign)
        elif which in ("speed_bump", "driveway"):
            counts.add(f"{which}s dropped (no channel for them)")
        else:
            counts.add("map features without data dropped")
    for lane in m.lanes.values():  # successors that point outside the scenario's map
        lane.successors = [i for i in lane.successors if i in m.lanes]
    for sign in signs:
        for lid in sign.lane:
            if int(lid) in m.lanes:
                lane = m.lanes[int(lid)]
                s_m = float(lane.path.project(np.array([[sign.position.x, sign.position.y]]))[0][0])
                m.stop_lines.append(StopLine(m.new_id(), lane.id, min(s_m, lane.path.length - 0.1), stop_sign=True))
    # signals: one light per controlled lane, its state at each of our frames (the WOMD step at or before it)
    step = np.clip(np.searchsorted(t_src, t_dst + 1e-6, side="right") - 1, 0, len(t_src) - 1)
    seen: dict[int, tuple[np.ndarray, tuple[float, float]]] = {}
    for k, dyn in enumerate(s.dynamic_map_states):
        for ls in dyn.lane_states:
            lid = int(ls.lane)
            if lid not in m.lanes:
                continue
            row, _ = seen.setdefault(lid, (np.full(len(t_src), UNKNOWN_LIGHT, np.int8), (ls.stop_point.x, ls.stop_point.y)))
            st = SIGNAL.get(ls.state)
            row[k] = LIGHT_STATES.index(st) if st is not None else UNKNOWN_LIGHT
    light_ids, rows = [], []
    for lid, (row, point) in seen.items():
        lane = m.lanes[lid]
        light = TrafficLight(m.new_id(), [lid], [(-1e9, "green")])  # the per-frame states below are what is drawn
        m.lights[light.id] = light
        s_m = float(lane.path.project(np.array([point]))[0][0])
        m.stop_lines.append(StopLine(m.new_id(), lid, min(s_m, lane.path.length - 0.1), light_id=light.id))
        light_ids.append(light.id)
        rows.append(row[step])
        counts.add("frames of a signal in an unknown state", int((row[step] == UNKNOWN_LIGHT).sum()))
    return m, light_ids, np.array(rows, dtype=np.int8).reshape(len(rows), len(t_dst))


def _route(m: RoadMap, ego: np.ndarray, now: int, counts: Counts) -> tuple[list[int], Path]:
    """The lanes the ego's track runs along from the current frame on, their centre lines joined (module doc)."""
    chain: list[int] = []
    for x, y, yaw, _ in ego[now:]:
        best, best_d = None, ROUTE_REACH_M
        for lane in m.lanes.values():
            s, _ = lane.path.project(np.array([[x, y]]))
            px, py, heading = lane.path.pose(float(s[0]))
            dist = math.hypot(x - px, y - py)  # to the nearest point of the lane (the signed offset is 0 in line beyond its end)
            if dist < best_d and abs((yaw - heading + np.pi) % (2 * np.pi) - np.pi) < ROUTE_HEADING_RAD:
                best, best_d = lane.id, dist
        if best is not None and (not chain or chain[-1] != best):
            chain.append(best)
    if not chain:
        counts.add("scenarios whose ego follows no lane: the logged track is the route")
        xy = ego[:, :2]
        keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-3])
        pts = xy[keep]
        if len(pts) < 2:  # standing still throughout: a stub along its heading
            pts = np.stack([xy[0], xy[0] + 5.0 * np.array([np.cos(ego[0, 2]), np.sin(ego[0, 2])])])
        lane = Lane(m.new_id(), Path(pts), LANE_WIDTH_M, 0.0)
        m.lanes[lane.id] = lane
        return [lane.id], lane.path
    return chain, Path(np.concatenate([m.lanes[i].path.xy for i in chain]))
