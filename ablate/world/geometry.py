"""Plane geometry for the world: arc-length paths, oriented boxes, polygons.

World frame: x east, y north, metres; headings in radians counter-clockwise from +x.
Nothing here knows about lanes or agents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SPACING_M = 0.5  # resampling step of every path: fine enough for 0.2 m rasters after interpolation


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(eq=False)
class Path:
    """A polyline parametrised by arc length s (metres), resampled every SPACING_M."""

    xy: np.ndarray  # (M, 2)
    s: np.ndarray = field(init=False)  # (M,)
    heading: np.ndarray = field(init=False)  # (M,) unwrapped, so np.interp is valid
    curvature: np.ndarray = field(init=False)  # (M,) 1/m, left turns positive

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, dtype=np.float64)
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        xy = np.concatenate([xy[:1], xy[1:][seg > 1e-9]])
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        n = max(int(np.ceil(s[-1] / SPACING_M)) + 1, 2)
        s_new = np.linspace(0.0, s[-1], n)
        self.xy = np.stack([np.interp(s_new, s, xy[:, 0]), np.interp(s_new, s, xy[:, 1])], axis=1)
        self.s = s_new
        d = np.gradient(self.xy, s_new, axis=0)
        self.heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self.curvature = np.gradient(self.heading, s_new)

    def at(self, values: np.ndarray, s: float) -> float:
        """values (M,) sampled on this path, linearly interpolated at one arc length: the simulation's
        inner loop calls this thousands of times, where np.interp's overhead would dominate."""
        step = self.s[1]
        u = min(max(s / step, 0.0), len(self.s) - 1.000001)
        i = int(u)
        f = u - i
        return float(values[i] * (1.0 - f) + values[i + 1] * f)

    def pose_at(self, s: float, d: float = 0.0) -> tuple[float, float, float]:
        """Scalar `pose`: (x, y, heading) at arc length s and lateral offset d."""
        h = self.at(self.heading, s)
        return self.at(self.xy[:, 0], s) - math.sin(h) * d, self.at(self.xy[:, 1], s) + math.cos(h) * d, h

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def pose(self, s: np.ndarray | float, d: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) at arc length s and lateral offset d (left positive)."""
        s = np.asarray(s, dtype=np.float64)
        h = np.interp(s, self.s, self.heading)
        x = np.interp(s, self.s, self.xy[:, 0]) - np.sin(h) * d
        y = np.interp(s, self.s, self.xy[:, 1]) + np.cos(h) * d
        return x, y, h

    def kappa(self, s: np.ndarray | float) -> np.ndarray:
        return np.interp(s, self.s, self.curvature)

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length and signed lateral offset of points (N, 2) on this path (nearest segment).

        The nearest vertex picks two candidate segments; only those are solved exactly."""
        pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
        xy = self.xy
        j = ((pts[:, None, :] - xy[None]) ** 2).sum(-1).argmin(1)  # (N,) nearest vertex
        seg = np.stack([np.clip(j - 1, 0, len(xy) - 2), np.clip(j, 0, len(xy) - 2)], 1)  # (N, 2)
        a, b = xy[seg], xy[seg + 1]  # (N, 2, 2)
        ab = b - a
        ab2 = np.maximum((ab**2).sum(-1), 1e-12)
        ap = pts[:, None, :] - a
        t = np.clip((ap * ab).sum(-1) / ab2, 0.0, 1.0)
        dist2 = ((ap - t[..., None] * ab) ** 2).sum(-1)
        k = dist2.argmin(1)
        rows = np.arange(len(pts))
        sj, tj = seg[rows, k], t[rows, k]
        s = self.s[sj] + tj * np.sqrt(ab2[rows, k])
        cross = ab[rows, k, 0] * ap[rows, k, 1] - ab[rows, k, 1] * ap[rows, k, 0]
        d = np.sign(cross) * np.sqrt(dist2[rows, k])
        return s, d

    def slice(self, s0: float, s1: float) -> Path:
        s = np.concatenate([[s0], self.s[(self.s > s0) & (self.s < s1)], [s1]])
        x, y, _ = self.pose(s)
        return Path(np.stack([x, y], 1))

    def offset(self, d: float) -> Path:
        x, y, _ = self.pose(self.s, d)
        return Path(np.stack([x, y], 1))

    def reversed(self) -> Path:
        """The same path driven the other way (uniform samples stay uniform: no resampling)."""
        out = Path.__new__(Path)
        out.xy, out.s = self.xy[::-1].copy(), self.s[-1] - self.s[::-1]
        out.heading, out.curvature = self.heading[::-1] + np.pi, -self.curvature[::-1]
        return out


def concat_paths(paths: list[Path]) -> Path:
    return Path(np.concatenate([p.xy for p in paths], axis=0))


def arc_points(start: np.ndarray, heading: float, radius: float, angle: float, step: float = SPACING_M) -> np.ndarray:
    """Points of a circular arc starting at `start` with `heading`; angle > 0 turns left."""
    n = max(int(abs(angle) * radius / step) + 1, 2)
    phi = np.linspace(0.0, angle, n)
    sign = 1.0 if angle >= 0 else -1.0
    cx = start[0] - sign * radius * np.sin(heading)
    cy = start[1] + sign * radius * np.cos(heading)
    a0 = heading - sign * np.pi / 2
    return np.stack([cx + radius * np.cos(a0 + phi), cy + radius * np.sin(a0 + phi)], 1)


def bezier_points(p0: np.ndarray, h0: float, p1: np.ndarray, h1: float, n: int = 60) -> np.ndarray:
    """Cubic Bezier from pose (p0, h0) to pose (p1, h1): a smooth connector through a junction."""
    k = np.linalg.norm(p1 - p0) * 0.45
    c0 = p0 + k * np.array([np.cos(h0), np.sin(h0)])
    c1 = p1 - k * np.array([np.cos(h1), np.sin(h1)])
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c0 + 3 * (1 - t) * t**2 * c1 + t**3 * p1


_UNIT_BOX = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # front-left, counter-clockwise


def box_corners(x, y, yaw, length, width) -> np.ndarray:
    """Corners (..., 4, 2) of oriented boxes, counter-clockwise from front-left (inputs broadcast)."""
    yaw = np.asarray(yaw, dtype=np.float64)[..., None]
    c, s = np.cos(yaw), np.sin(yaw)
    lx = _UNIT_BOX[:, 0] * (np.asarray(length, dtype=np.float64)[..., None] / 2)  # along the heading
    ly = _UNIT_BOX[:, 1] * (np.asarray(width, dtype=np.float64)[..., None] / 2)  # to the left
    cx = np.asarray(x, dtype=np.float64)[..., None] + c * lx - s * ly
    cy = np.asarray(y, dtype=np.float64)[..., None] + s * lx + c * ly
    return np.stack([cx, cy], -1)


def convex_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Whether convex quads a (..., 4, 2) and b (..., 4, 2) overlap (separating-axis test).

    `margin` > 0 demands a clearance of that many metres along every axis.
    """
    a, b = np.broadcast_arrays(a, b)
    overlap = np.ones(a.shape[:-2], dtype=bool)
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=-2) - poly
        normals = np.stack([-edges[..., 1], edges[..., 0]], -1)
        normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
        pa = np.einsum("...kd,...jd->...kj", normals, a)  # (..., 4 axes, 4 corners)
        pb = np.einsum("...kd,...jd->...kj", normals, b)
        sep = (pa.max(-1) + margin < pb.min(-1)) | (pb.max(-1) + margin < pa.min(-1))
        overlap &= ~sep.any(-1)
    return overlap


def points_in_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd ray casting: which of pts (N, 2) lie inside polygon (M, 2)."""
    pts = np.atleast_2d(pts)
    x, y = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = poly[:, 0][None], poly[:, 1][None]
    x1, y1 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = ((y0 > y) != (y1 > y)) & (x < (x1 - x0) * (y - y0) / np.where(y1 == y0, 1e-12, y1 - y0) + x0)
    return crosses.sum(1) % 2 == 1


def strip_polygon(path: Path, width: float, s0: float, s1: float, d0: float = 0.0) -> np.ndarray:
    """Polygon (M, 2) covering a path between s0 and s1, `width` wide around lateral offset d0."""
    s0, s1 = max(s0, 0.0), min(s1, path.length)
    n = max(int((s1 - s0) / 1.0) + 2, 2)
    s = np.linspace(s0, s1, n)
    lx, ly, _ = path.pose(s, d0 + width / 2)
    rx, ry, _ = path.pose(s, d0 - width / 2)
    return np.concatenate([np.stack([lx, ly], 1), np.stack([rx, ry], 1)[::-1]])
