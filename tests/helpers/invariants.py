"""Checks of the expert's behaviour over a whole simulated scene (shared by tests and debugging)."""

from __future__ import annotations

import numpy as np

from ablate.drive.rollout import contact
from ablate.world import Scene
from ablate.world.geometry import box_corners, points_in_polygon


def violations(scene: Scene) -> list[str]:
    sim, cfg, m = scene.sim, scene.cfg, scene.map
    e = cfg.expert
    ego = sim.tracks[0]
    L, W = sim.dims[0]
    s = sim.ego_s
    front = s + L / 2
    out: list[str] = []
    route = scene.spec.ego.route
    starts = np.concatenate([[0.0], np.cumsum([m.lanes[i].path.length for i in route])[:-1]])
    for line in m.stop_lines:
        if line.lane_id not in route:
            continue
        s_line = starts[route.index(line.lane_id)] + line.s_m
        crossed = np.nonzero((front[:-1] <= s_line) & (front[1:] > s_line))[0]
        for k in crossed:
            if line.light_id is not None and scene.light_state(line.light_id, k + 1) == 2:
                out.append(f"ran the red light {line.light_id} at t={sim.times[k + 1]:.1f}")
            if line.stop_sign:
                before = (front[: k + 1] > s_line - 4.0) & (ego[: k + 1, 3] < 0.1)
                if not before.any() and front[0] < s_line - 4.0:
                    out.append(f"no full stop at stop sign {line.id} (crossed at t={sim.times[k + 1]:.1f})")
    ego_boxes = box_corners(ego[:, 0], ego[:, 1], ego[:, 2], L, W)  # (T, 4, 2)
    for step in range(len(sim.times)):  # between the recorded steps too
        if (hit := contact(sim.tracks, sim.dims, step)) is not None:
            k = hit[1]
            out.append(f"overlaps {sim.types[k]} {sim.ids[k]} at t={sim.times[step] + hit[0] * cfg.dt_s:.2f}")
            break
    for k in range(1, len(sim.ids)):
        tr = sim.tracks[k]
        if sim.types[k] == "vehicle":
            s_j, d_j = sim.route.project(tr[:, :2])
            gap = s_j - s - (L + sim.dims[k][0]) / 2
            ahead = (np.abs(d_j) < 1.0) & (s_j > s) & (np.cos(tr[:, 2] - ego[:, 2]) > 0.9)
            if (ahead & (gap < e.min_gap_m / 2)).any():
                out.append(f"gap to vehicle {sim.ids[k]} fell to {gap[ahead].min():.2f} m")
    polys = m.drivable_polygons()
    corners = ego_boxes.reshape(-1, 2)
    inside = np.zeros(len(corners), dtype=bool)
    for p in polys:
        inside |= points_in_polygon(corners, p)
    if not inside.all():
        t_bad = sim.times[np.nonzero(~inside)[0][0] // 4]
        out.append(f"left the drivable area at t={t_bad:.1f}")
    lane_at = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(route) - 1)
    limit = np.array([m.lanes[route[k]].speed_limit_mps for k in lane_at])
    if (ego[:, 3] > limit + 0.5).any():
        k = int(np.argmax(ego[:, 3] - limit))
        out.append(f"speed {ego[k, 3]:.2f} above the limit {limit[k]:.2f} at t={sim.times[k]:.1f}")
    acc = np.diff(ego[:, 3]) / cfg.dt_s
    if acc.max() > e.accel_max_mps2 + 1e-6 or acc.min() < -e.decel_max_mps2 - 1e-6:
        out.append(f"acceleration {acc.min():.2f}..{acc.max():.2f} out of bounds")
    jerk = np.diff(acc) / cfg.dt_s
    calm = (acc[1:] > -e.decel_comfort_mps2) & (acc[:-1] > -e.decel_comfort_mps2)  # braking hard is not jerk-limited
    if (np.abs(jerk[calm]) > e.jerk_max_mps3 + 1e-6).any():
        out.append(f"jerk {np.abs(jerk[calm]).max():.1f} m/s^3 above the bound")
    ds = np.linalg.norm(np.diff(ego[:, :2], axis=0), axis=1)
    moving = ds > 0.5
    kappa = np.abs(np.diff(np.unwrap(ego[:, 2])))[moving] / ds[moving]
    if (kappa > e.curvature_max_1pm * 1.1).any():
        out.append(f"curvature {kappa.max():.3f} 1/m above the bound")
    return out
