"""Scene -> ego-centred, heading-up uint8 rasters: the 17 input channels and the targets.

Static map layers are drawn once per scene into a world-aligned canvas that covers every
requested frame, then warped into each frame (one cv2.warpAffine per three channels);
dynamic layers are drawn per frame, all boxes of a channel in one cv2.fillPoly call.
Coordinates are sub-pixel: cv2's fixed-point `shift` with anti-aliased edges (cv2 resolves a filled
polygon's edges to 1/16 px across a row but to whole rows down the image).
`naive=True` draws everything per frame and per object instead (the benchmark's baseline).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ablate.raster.channels import channel_names, target_names
from ablate.raster.config import RasterConfig
from ablate.raster.frame import ego_px
from ablate.world.geometry import box_corners, wrap_angle
from ablate.world.map import light_strip, stop_line_polygon, stop_sign_position
from ablate.world.scene import Scene

SHIFT = 4  # cv2 fixed-point bits: 1/16 px
SCALE = 1 << SHIFT
SPEED_SCALE_MPS = 20.0  # speed-limit channel: 255 at this speed
LIGHT_VALUES = (85, 170, 255)  # green, yellow, red: red brightest (ChauffeurNet)
FOLLOW_TURN_RAD = 0.2  # Renderer.follow: how far a view may turn from its canvas's heading
STATIC = ("roadmap_lanes", "roadmap_stops", "roadmap_crosswalks", "speed_limit", "drivable")


@dataclass
class Raster:
    inputs: np.ndarray  # (C, H, W) uint8, CHANNELS order
    targets: np.ndarray  # (2 + 2K, H, W) uint8, TARGETS order
    ego_past: np.ndarray  # (P, 4) ego frame at t = 0: x forward m, y left m, heading rad, speed m/s
    ego_future: np.ndarray  # (K, 4) same frame
    objects_future: np.ndarray  # (N, K, 5) x, y, heading, length, width in the same frame


def ego_matrix(pose: np.ndarray, cfg: RasterConfig) -> np.ndarray:
    """3x3 affine world (x, y) -> pixel (col, row), pixel centres at integers (OpenCV's convention: the edge
    coordinates of `frame` minus a half), heading up."""
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    c, s, k = np.cos(yaw), np.sin(yaw), 1.0 / cfg.m_per_px
    cx, cy = (v - 0.5 for v in ego_px(cfg.size_px, cfg.ego_ahead_frac))
    return np.array([[s * k, -c * k, cx - (x * s - y * c) * k],
                     [-c * k, -s * k, cy + (x * c + y * s) * k],
                     [0.0, 0.0, 1.0]])


def view_corners(to: np.ndarray, pose: np.ndarray, cfg: RasterConfig) -> np.ndarray:
    """(4, 2) the view's corners at `pose` (one pixel outside it), mapped by `to` (a 3x3 affine of world points)."""
    n = cfg.size_px
    px = np.array([[-1, -1, 1], [n, -1, 1], [n, n, 1], [-1, n, 1]], dtype=np.float64)
    return (px @ (to @ np.linalg.inv(ego_matrix(pose, cfg))).T)[:, :2]


def to_ego_frame(pose: np.ndarray, tracks: np.ndarray) -> np.ndarray:
    """(..., >=3) world x, y, yaw -> ego frame x forward, y left, heading relative."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    dx, dy = tracks[..., 0] - pose[0], tracks[..., 1] - pose[1]
    out = np.array(tracks, dtype=np.float64, copy=True)
    out[..., 0], out[..., 1] = dx * c + dy * s, -dx * s + dy * c
    out[..., 2] = (tracks[..., 2] - pose[2] + np.pi) % (2 * np.pi) - np.pi
    return out


def _fixed(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Transform (..., 2) world points with m and convert to cv2 fixed point."""
    q = pts @ m[:2, :2].T + m[:2, 2]
    return np.round(q * SCALE).astype(np.int32)


class StaticGeometry:
    """The map's drawable geometry in world coordinates, built once per scene."""

    def __init__(self, scene: Scene) -> None:
        m = scene.map
        self.boundaries, self.centres, self.speeds = [], [], []
        for lane in m.lanes.values():
            self.centres.append(lane.path.xy)
            self.speeds.append((lane.path.xy, int(min(255, round(255 * lane.speed_limit_mps / SPEED_SCALE_MPS)))))
            if not lane.in_junction and not m.lines:
                for side in (1, -1):
                    x, y, _ = lane.path.pose(lane.path.s, side * lane.width_m / 2)
                    self.boundaries.append(np.stack([x, y], 1))
        self.boundaries += list(m.lines)
        self.stop_polys = [stop_line_polygon(m, l) for l in m.stop_lines]
        octagon = 0.7 * np.stack([np.cos(np.arange(8) * np.pi / 4 + np.pi / 8), np.sin(np.arange(8) * np.pi / 4 + np.pi / 8)], 1)
        self.stop_polys += [stop_sign_position(m, l) + octagon for l in m.stop_lines if l.stop_sign]
        self.crosswalks = [c.polygon for c in m.crosswalks]
        self.drivable = m.drivable_polygons()
        route, half = scene.sim.route, 0.4 * m.lanes[scene.spec.ego.route[0]].width_m
        self.route_s = route.s[::2]
        self.route_sides = [np.stack(route.pose(self.route_s, d)[:2], 1) for d in (half, -half)]
        lines = [(l, l.light_id) for l in m.stop_lines if l.light_id is not None]
        self.lights = [light_strip(m, l) for l, _ in lines]
        self.light_rows = np.array([scene.sim.light_ids.index(i) for _, i in lines], dtype=np.int64)

    def route_polygon(self, s_lo: float, s_hi: float) -> np.ndarray:
        """The intended route near the ego: a strip 0.8 lane widths wide over [s_lo, s_hi]."""
        i0, i1 = np.searchsorted(self.route_s, [s_lo, s_hi])
        i1 = max(i1, i0 + 2)
        left, right = self.route_sides
        return np.concatenate([left[i0:i1], right[i0:i1][::-1]])


def _fill(img: np.ndarray, polys: list[np.ndarray] | np.ndarray, value: int) -> None:
    """Fill the union of fixed-point polygons. cv2 fills a list of polygons even-odd, which cuts holes
    where two overlap, so one call serves only polygons whose bounding boxes are disjoint."""
    if len(polys) > 1:
        lo = np.array([p.min(0) for p in polys]) if isinstance(polys, list) else polys.min(1)
        hi = np.array([p.max(0) for p in polys]) if isinstance(polys, list) else polys.max(1)
        apart = (lo[:, None] > hi[None]) | (hi[:, None] < lo[None])  # (N, N, 2)
        touching = np.asarray(~apart.any(-1))
        np.fill_diagonal(touching, False)
        if not touching.any():
            cv2.fillPoly(img, list(polys), value, cv2.LINE_AA, SHIFT)
            return
    for p in polys:
        cv2.fillPoly(img, [p], value, cv2.LINE_AA, SHIFT)


def _draw_static(layers: list[np.ndarray], geo: StaticGeometry, m: np.ndarray, line_px: int, naive: bool) -> None:
    lanes, stops, crosswalks, speed, drivable = layers

    def lines(img, polylines, value):
        pts = [_fixed(m, p) for p in polylines]
        if naive:
            for p in pts:
                cv2.polylines(img, [p], False, value, line_px, cv2.LINE_AA, SHIFT)
        elif pts:
            cv2.polylines(img, pts, False, value, line_px, cv2.LINE_AA, SHIFT)

    _fill(drivable, [_fixed(m, p) for p in geo.drivable], 255)
    lines(lanes, geo.centres, 96)
    lines(lanes, geo.boundaries, 255)
    _fill(stops, [_fixed(m, p) for p in geo.stop_polys], 255)
    _fill(crosswalks, [_fixed(m, p) for p in geo.crosswalks], 255)
    for value in sorted({v for _, v in geo.speeds}):
        lines(speed, [p for p, v in geo.speeds if v == value], value)


class Renderer:
    """Renders frames of one scene; the static canvas covers every frame in `frames`, and `reach_m` more around
    them (a drive's later views, `follow`)."""

    def __init__(self, scene: Scene, cfg: RasterConfig, frames: list[int] | range | None = None, naive: bool = False,
                 reach_m: float = 0.0) -> None:
        self.scene, self.cfg, self.naive, self.reach_m = scene, cfg, naive, reach_m
        self.frames = list(frames) if frames is not None else [scene.index]
        self.geo = StaticGeometry(scene)
        self.line_px = max(1, int(round(cfg.line_width_m / cfg.m_per_px)))
        self.P, self.K = scene.cfg.past_frames, scene.cfg.future_steps
        self.names, self.tnames = channel_names(self.P), target_names(self.K)
        if not naive:
            self._build_canvas()

    def _build_canvas(self) -> None:
        """One canvas for all frames, at the raster's scale, turned to the ego's mean heading: each frame's
        warp is then close to a translation, which reads the canvas row by row (cache-friendly)."""
        cfg = self.cfg
        poses = self.scene.sim.tracks[0, self.frames]
        mean_yaw = float(np.arctan2(np.sin(poses[:, 2]).mean(), np.cos(poses[:, 2]).mean()))
        base = ego_matrix(np.array([0.0, 0.0, mean_yaw]), cfg)
        corners = np.concatenate([view_corners(base, p, cfg) for p in poses])
        lo, hi = np.floor(corners.min(0)) - 2, np.ceil(corners.max(0)) + 2
        lo, hi = lo - np.ceil(self.reach_m / cfg.m_per_px), hi + np.ceil(self.reach_m / cfg.m_per_px)
        self.canvas_m = np.array([[1.0, 0.0, -lo[0]], [0.0, 1.0, -lo[1]], [0.0, 0.0, 1.0]]) @ base
        w, h = int(hi[0] - lo[0]), int(hi[1] - lo[1])
        layers = [np.zeros((h, w), np.uint8) for _ in STATIC]
        _draw_static(layers, self.geo, self.canvas_m, self.line_px, naive=False)
        self.canvas = (np.dstack(layers[:4]), layers[4])  # cv2 warps 4 channels faster than 1 to 3
        self.canvas_inv = np.linalg.inv(self.canvas_m)
        self._canvas_px, self._canvas_yaw = np.array([w - 1, h - 1], dtype=np.float64), mean_yaw

    def follow(self, scene: Scene, max_turn_rad: float = FOLLOW_TURN_RAD) -> bool:
        """Render `scene` from now on (the same map and route: a drive's next step) if the canvas covers its
        current view and was drawn at nearly its heading; False, and nothing changed, where not (build a new
        Renderer). A canvas turned against the view resamples its lines: within `max_turn_rad`, under
        2 grey levels (of 255) on average from a fresh canvas, all of it on the lines' edges."""
        if self.naive:
            self.scene = scene
            return True
        if abs(float(wrap_angle(float(scene.ego_pose[2]) - self._canvas_yaw))) > max_turn_rad:
            return False
        corners = view_corners(self.canvas_m, scene.ego_pose, self.cfg)
        if (corners < 0).any() or (corners > self._canvas_px).any():
            return False
        self.scene = scene
        return True

    def _static(self, m: np.ndarray, out: np.ndarray, drivable: np.ndarray | None) -> None:
        """Roadmap (3) and speed limit into out[:4]; the drivable area into `drivable` if given."""
        n = self.cfg.size_px
        if self.naive:
            layers = [out[0], out[1], out[2], out[3], drivable if drivable is not None else np.zeros((n, n), np.uint8)]
            _draw_static(layers, self.geo, m, self.line_px, naive=True)
            return
        a = (m @ self.canvas_inv)[:2]
        out[:4] = cv2.warpAffine(self.canvas[0], a, (n, n), flags=cv2.INTER_LINEAR).transpose(2, 0, 1)
        if drivable is not None:
            drivable[:] = cv2.warpAffine(self.canvas[1], a, (n, n), flags=cv2.INTER_LINEAR)

    def render(self, index: int | None = None, targets: bool = True) -> Raster:
        """The frame `index` (default: the scene's current one); `targets=False` skips the target images."""
        sc = self.scene if index is None else self.scene.at(index)
        f, P, K, n = sc.index, self.P, self.K, self.cfg.size_px
        sim, pose = sc.sim, sc.ego_pose
        m = ego_matrix(pose, self.cfg)
        inputs = np.zeros((len(self.names), n, n), np.uint8)
        tgt = np.zeros((len(self.tnames), n, n), np.uint8) if targets else None
        self._static(m, inputs, None if tgt is None else tgt[0])  # roadmap (3), speed limit; drivable
        L, W = sc.ego_dims
        past, fut = sc.ego_past, sc.ego_future
        span = P + K if targets else P
        tr = sim.tracks[1:, f - P + 1 : f - P + 1 + span]  # (N, span, 4): other agents, past frames then future
        dims = sim.dims[1:]
        boxes = _fixed(m, box_corners(tr[..., 0], tr[..., 1], tr[..., 2], dims[:, None, 0], dims[:, None, 1]))
        # culling and overlap tests on centres: a box wholly outside the view costs a cv2 call for nothing
        centres = tr[..., :2] @ m[:2, :2].T + m[:2, 2]  # (N, span, 2) pixels
        radius = np.hypot(dims[:, 0], dims[:, 1]) / (2 * self.cfg.m_per_px) + 1.0  # (N,) pixels
        seen = ((centres > -radius[:, None, None]) & (centres < n + radius[:, None, None])).all(-1)  # (N, span)
        ego_track = sim.tracks[0, f : f + K + 1]  # now, then the expert's future
        ego = _fixed(m, box_corners(ego_track[:, 0], ego_track[:, 1], ego_track[:, 2], L, W))
        draw = self._draw_each if self.naive else _fill
        # inputs: the route near the ego, ego past poses as dots, the current ego box
        s_ego, reach = float(sim.ego_s[f]), self.cfg.fov_m  # the view's far corner is 0.94 fov away
        draw(inputs[4], [_fixed(m, self.geo.route_polygon(s_ego - reach, s_ego + reach))], 255)
        r = max(1, int(round(0.5 / self.cfg.m_per_px))) * SCALE
        for p in _fixed(m, past[:, :2]):
            cv2.circle(inputs[5], (int(p[0]), int(p[1])), r, 255, -1, cv2.LINE_AA, SHIFT)
        draw(inputs[6], ego[:1], 255)
        # traffic lights and objects over the past frames
        lights = [_fixed(m, poly) for poly in self.geo.lights]
        states = sim.light_states[self.geo.light_rows, f - P + 1 : f + 1]  # (lines, P)
        for k in range(P):
            for state, value in enumerate(LIGHT_VALUES):
                polys = [poly for poly, st in zip(lights, states[:, k]) if st == state]
                if polys:
                    draw(inputs[7 + k], polys, value)
            self._objects(inputs[7 + P + k], boxes, centres, radius, seen, k)
        future = to_ego_frame(pose, fut)
        if tgt is None:
            return Raster(inputs, np.zeros((0, n, n), np.uint8), to_ego_frame(pose, past), future, np.zeros((0, K, 5), np.float32))
        # targets: the cause mask, future ego boxes, future object boxes
        for cause in sc.causes:
            draw(tgt[1], [_fixed(m, p) for p in cause.polygons], 255)
        for k in range(K):
            draw(tgt[2 + k], ego[1 + k : 2 + k], 255)
            self._objects(tgt[2 + K + k], boxes, centres, radius, seen, P + k)
        obj = to_ego_frame(pose, tr[:, P:, :3])
        objects_future = np.concatenate([obj, np.broadcast_to(dims[:, None, :], obj.shape[:2] + (2,))], -1)
        return Raster(inputs, tgt, to_ego_frame(pose, past), future, objects_future.astype(np.float32))

    def _objects(self, img: np.ndarray, boxes: np.ndarray, centres: np.ndarray, radius: np.ndarray,
                 seen: np.ndarray, k: int) -> None:
        """All boxes of frame k in one cv2 call when no two can touch (else one call each: a union, not even-odd)."""
        idx = np.nonzero(seen[:, k])[0]
        if self.naive or len(idx) < 2:
            (self._draw_each if self.naive else _fill)(img, boxes[idx, k], 255)
            return
        c, r = centres[idx, k], radius[idx]
        d2 = ((c[:, None] - c[None]) ** 2).sum(-1)
        near = d2 < (r[:, None] + r[None]) ** 2
        if near.sum() > len(idx):  # more than the diagonal
            for p in boxes[idx, k]:
                cv2.fillPoly(img, [p], 255, cv2.LINE_AA, SHIFT)
        else:
            cv2.fillPoly(img, list(boxes[idx, k]), 255, cv2.LINE_AA, SHIFT)

    @staticmethod
    def _draw_each(img: np.ndarray, polys, value: int) -> None:
        """The baseline: plain cv2 calls, one per polygon, nothing shared between frames."""
        for p in polys:
            cv2.fillPoly(img, [np.asarray(p, dtype=np.int32)], value, cv2.LINE_AA, SHIFT)


def render(scene: Scene, cfg: RasterConfig) -> Raster:
    """Input channels (C, H, W) uint8 and targets of the scene's current frame."""
    return Renderer(scene, cfg).render()
