"""The road map: lanes with connectivity, stop lines, stop signs, crosswalks, traffic lights.

Right-hand traffic. A road is built from a reference path: lanes in the path's direction lie
to its right, oncoming lanes to its left. Roads are cut at junctions so that every lane is
an edge of the lane graph (approach -> junction -> exit).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ablate.world.geometry import Path, bezier_points, strip_polygon

LIGHT_STATES = ("green", "yellow", "red")


@dataclass(eq=False)
class Lane:
    id: int
    path: Path
    width_m: float
    speed_limit_mps: float
    successors: list[int] = field(default_factory=list)
    in_junction: bool = False

    def polygon(self) -> np.ndarray:
        return strip_polygon(self.path, self.width_m, 0.0, self.path.length)


@dataclass(eq=False)
class StopLine:
    """A line across `lane_id` at arc length `s_m`; controlled by a light, a stop sign, or (yield) nothing."""

    id: int
    lane_id: int
    s_m: float
    light_id: int | None = None
    stop_sign: bool = False


@dataclass(eq=False)
class Crosswalk:
    id: int
    polygon: np.ndarray  # (4, 2)
    lane_ids: list[int]  # lanes that cross it


@dataclass(eq=False)
class TrafficLight:
    id: int
    lane_ids: list[int]
    phases: list[tuple[float, str]]  # (start time s, state), sorted by time

    def state(self, t: float) -> str:
        st = self.phases[0][1]
        for t0, s in self.phases:
            if t >= t0 - 1e-9:
                st = s
        return st


@dataclass(eq=False)
class RoadMap:
    lanes: dict[int, Lane] = field(default_factory=dict)
    stop_lines: list[StopLine] = field(default_factory=list)
    crosswalks: list[Crosswalk] = field(default_factory=list)
    lights: dict[int, TrafficLight] = field(default_factory=dict)
    junctions: list[np.ndarray] = field(default_factory=list)  # drivable polygons not covered by lanes
    # polylines drawn as the lanes' boundaries instead of their widths' edges (a log's road lines and edges)
    lines: list[np.ndarray] = field(default_factory=list)
    _next_id: int = 1000
    _paths: dict[tuple[int, ...], Path] = field(default_factory=dict)

    def new_id(self) -> int:
        self._next_id += 1
        return self._next_id

    def add_lane(self, path: Path, width: float, speed: float, in_junction: bool = False) -> Lane:
        lane = Lane(self.new_id(), path, width, speed, in_junction=in_junction)
        self.lanes[lane.id] = lane
        return lane

    def connect(self, a: Lane, b: Lane) -> None:
        a.successors.append(b.id)

    def route_path(self, lane_ids: list[int]) -> Path:
        """The centreline of consecutive lanes as one path (cached: many agents share a chain)."""
        key = tuple(lane_ids)
        if key not in self._paths:
            for a, b in zip(lane_ids, lane_ids[1:]):
                if b not in self.lanes[a].successors:
                    raise ValueError(f"lane {b} does not follow lane {a}")
            self._paths[key] = Path(np.concatenate([self.lanes[i].path.xy for i in lane_ids]))
        return self._paths[key]

    def drivable_polygons(self, pad_m: float = 0.0) -> list[np.ndarray]:
        """The lanes' polygons and the junction areas. `pad_m` widens each lane by that much on either side: two
        lanes that share an edge on a curve are chords of it sampled at different points, and leave millimetre
        slivers between them that a point test would call off the road."""
        return [strip_polygon(lane.path, lane.width_m + 2 * pad_m, 0.0, lane.path.length) if pad_m else lane.polygon()
                for lane in self.lanes.values()] + list(self.junctions)


@dataclass
class Road:
    """Lanes of one two-way road, per direction (+1 along the reference, -1 against), per segment."""

    ref: Path
    cuts: list[float]  # segment boundaries along ref, [0, ..., length]
    lanes: dict[tuple[int, int, int], Lane]  # (direction, lane index from the centre, segment) -> Lane
    n_lanes: int
    width_m: float

    @property
    def half_width_m(self) -> float:
        return self.n_lanes * self.width_m

    def chain(self, direction: int, index: int) -> list[int]:
        segs = range(len(self.cuts) - 1)
        order = segs if direction > 0 else reversed(segs)
        return [self.lanes[(direction, index, k)].id for k in order]


def add_road(m: RoadMap, ref: Path, n_lanes: int, width: float, speed: float, cuts: list[float],
             junction_segments: tuple[int, ...] = ()) -> Road:
    """Two-way road along `ref`, cut at `cuts` (arc lengths strictly inside the path)."""
    bounds = [0.0, *cuts, ref.length]
    lanes: dict[tuple[int, int, int], Lane] = {}
    for direction in (1, -1):
        for i in range(n_lanes):
            offset = -direction * (i + 0.5) * width  # right-hand traffic
            for k in range(len(bounds) - 1):
                seg = ref.slice(bounds[k], bounds[k + 1]).offset(offset)
                if direction < 0:
                    seg = seg.reversed()
                lanes[(direction, i, k)] = m.add_lane(seg, width, speed, in_junction=k in junction_segments)
            order = list(range(len(bounds) - 1) if direction > 0 else range(len(bounds) - 2, -1, -1))
            for a, b in zip(order, order[1:]):
                m.connect(lanes[(direction, i, a)], lanes[(direction, i, b)])
    return Road(ref, bounds, lanes, n_lanes, width)


def connector(m: RoadMap, a: Lane, b: Lane, speed: float) -> Lane:
    """A turning lane through a junction from the end of `a` to the start of `b`."""
    p0, p1 = a.path.xy[-1], b.path.xy[0]
    pts = bezier_points(p0, float(a.path.heading[-1]), p1, float(b.path.heading[0]))
    lane = m.add_lane(Path(pts), min(a.width_m, b.width_m), speed, in_junction=True)
    m.connect(a, lane)
    m.connect(lane, b)
    return lane


def stop_line_polygon(m: RoadMap, line: StopLine, depth_m: float = 0.6) -> np.ndarray:
    lane = m.lanes[line.lane_id]
    return strip_polygon(lane.path, lane.width_m, line.s_m - depth_m, line.s_m)


def stop_sign_position(m: RoadMap, line: StopLine) -> np.ndarray:
    lane = m.lanes[line.lane_id]
    x, y, _ = lane.path.pose(line.s_m - 1.0, -(lane.width_m / 2 + 1.2))
    return np.array([float(x), float(y)])


def crosswalk_polygon(ref: Path, s: float, half_width: float, depth: float = 3.0) -> np.ndarray:
    return strip_polygon(ref, 2 * half_width + 1.0, s - depth / 2, s + depth / 2)


LIGHT_STRIP_M = 15.0  # how much of a controlled lane before its stop line shows the light's state
LIGHT_STRIP_WIDTH_M = 1.0


def light_strip(m: RoadMap, line: StopLine) -> np.ndarray:
    """Where a traffic light is drawn: its lane's centre for the last LIGHT_STRIP_M before the line."""
    lane = m.lanes[line.lane_id]
    return strip_polygon(lane.path, LIGHT_STRIP_WIDTH_M, line.s_m - LIGHT_STRIP_M, line.s_m)
