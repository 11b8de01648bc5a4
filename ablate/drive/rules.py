"""What a closed-loop drive did, judged by the world's own geometry and rules: one dict of metrics per scene.

Every metric reads the recorded drive (world-frame tracks, light states, the pedestrians' crossing state, what
would have bound the expert), never the policy, so a hand-made trajectory is judged exactly like a model's.
The ego's place on its route comes from projecting its recorded pose onto the route, not from the simulator's
own state.

Score (in the spirit of nuPlan's and NAVSIM's): multiplicative gates times a weighted mean,

    score = [no at-fault collision] * [never off-road] * [no red light run] * [no stop sign rolled]
            * (5 * min(progress, 1) + 5 * [min TTC >= 0.95 s] + 2 * [comfortable]) / 12

with comfortable = max |jerk| <= 8.37 m/s^3 and max |lateral acceleration| <= 4.89 m/s^2 (nuPlan's bounds).
"""

from __future__ import annotations

import numpy as np

from ablate.drive.rollout import OFFROAD_TOL_M, Drive, contact, on_drivable, poses_between
from ablate.world.geometry import box_corners, convex_overlap
from ablate.world.map import LIGHT_STATES

RED = LIGHT_STATES.index("red")
STOPPED_MPS = 0.1  # a full stop (the expert's own threshold at a stop sign)
SIGN_REACH_M = 4.0  # a stop counts for a sign when the front is this close to its line (the expert's)
SPEEDING_TOL_MPS = 0.5
MIN_PROGRESS_M = 1.0  # below this the expert's progress is no yardstick (nuPlan's rule): progress counts 1
TTC_HORIZON_S, TTC_OK_S = 3.0, 0.95
JERK_OK, LAT_ACC_OK = 8.37, 4.89
RULES = ("collision", "collision_at_fault", "offroad", "offroute", "red_light", "stop_sign", "crosswalk_yield",
         "speeding", "stuck")
METRICS = RULES + ("ttc_min_s", "progress", "jerk_max", "jerk_rms", "lat_acc_max", "score")


def judge(drive: Drive, reference: Drive, stuck_s: float = 3.0) -> dict[str, float]:
    """The metrics of one drive; `reference` is the expert's drive of the same scene (progress is relative to it)."""
    now, end = drive.now, drive.step
    T = slice(now, end + 1)
    ego = drive.tracks[0, T]  # (n, 4) world x, y, yaw, v
    path, veh = drive.ego.path, drive.ego
    whole_s, whole_d = path.project(drive.tracks[0, : end + 1, :2])  # the recorded past too (a stop before t = 0)
    s, d = whole_s[now:], whole_d[now:]
    front, whole_front = s + veh.L / 2, whole_s + veh.L / 2
    out: dict[str, float] = {}
    hit = _first_collision(drive, T)
    out["collision"] = float(hit is not None)
    out["collision_at_fault"] = float(hit is not None and hit[1])
    tol = 2 * OFFROAD_TOL_M
    corners = box_corners(ego[:, 0], ego[:, 1], ego[:, 2], veh.L - tol, veh.W - tol).reshape(-1, 2)
    out["offroad"] = float(not on_drivable(corners, drive._drivable).all())
    lane_w = drive.m.lanes[drive.spec.ego.route[0]].width_m
    out["offroute"] = float((np.abs(d) > lane_w).any())
    lights = drive.light_states[:, T]
    rows = {lid: k for k, lid in enumerate(drive.result.light_ids)}
    red = signs = 0
    for s_line, line in veh.stops:
        crossed = np.nonzero((front[:-1] < s_line) & (front[1:] >= s_line))[0]
        if not len(crossed):
            continue
        i = int(crossed[0])
        if line.light_id is not None:
            red |= bool(lights[rows[line.light_id], i] == RED and lights[rows[line.light_id], i + 1] == RED)
        elif line.stop_sign:  # a stop before the closed loop began counts too: the whole recorded track
            g = s_line - whole_front[: now + i + 1]
            signs |= not ((g <= SIGN_REACH_M) & (g >= -0.5) & (drive.tracks[0, : now + i + 1, 3] < STOPPED_MPS)).any()
    out["red_light"], out["stop_sign"] = float(red), float(signs)
    out["crosswalk_yield"] = float(_crosswalk_violation(drive, s, T))
    limit = np.array([drive.m.lanes[lid].speed_limit_mps for lid in drive.spec.ego.route])
    limit = np.where(limit > 0, limit, np.inf)  # a lane without a limit (a log's may have none) is never exceeded
    lane = np.clip(np.searchsorted([veh.lane_start[lid] for lid in drive.spec.ego.route], s, side="right") - 1,
                   0, len(limit) - 1)
    out["speeding"] = float((ego[:, 3] > limit[lane] + SPEEDING_TOL_MPS).any())
    free = np.array([not b for b in drive.binding[now:end]] + [False])
    still = (ego[:, 3] < STOPPED_MPS) & free
    out["stuck"] = float(_longest_run(still) * drive.dt >= stuck_s)
    out["ttc_min_s"] = _ttc_min(drive, T)
    ref_s, _ = reference.ego.path.project(reference.tracks[0, [reference.now, reference.step], :2])
    ref_progress = ref_s[1] - ref_s[0]  # where the expert stays put (a red light throughout), so may the ego
    out["progress"] = float((s[-1] - s[0]) / ref_progress) if ref_progress >= MIN_PROGRESS_M else 1.0
    a = np.diff(ego[:, 3]) / drive.dt
    jerk = np.diff(a) / drive.dt if len(a) > 1 else np.zeros(1)
    yaw_rate = np.diff(np.unwrap(ego[:, 2])) / drive.dt
    lat = ego[1:, 3] * yaw_rate if len(yaw_rate) else np.zeros(1)
    out["jerk_max"], out["jerk_rms"] = float(np.abs(jerk).max()), float(np.sqrt((jerk**2).mean()))
    out["lat_acc_max"] = float(np.abs(lat).max())
    gates = (1 - out["collision_at_fault"]) * (1 - out["offroad"]) * (1 - out["red_light"]) * (1 - out["stop_sign"])
    comfort = out["jerk_max"] <= JERK_OK and out["lat_acc_max"] <= LAT_ACC_OK
    out["score"] = gates * (5 * min(max(out["progress"], 0.0), 1.0) + 5 * (out["ttc_min_s"] >= TTC_OK_S) + 2 * comfort) / 12
    return out


def _first_collision(drive: Drive, T: slice) -> tuple[int, bool] | None:
    """(step, at fault) of the first contact with any other agent, looked for between the recorded steps too
    (`rollout.contact`). Not at fault: hit from behind (the other's centre behind the ego's and heading the same
    way, faster) or hit by a moving agent while standing still."""
    recorded = drive.tracks[:, : T.stop]  # a drive that ended early has no poses after its end: nothing to meet there
    for step in range(T.start, T.stop):
        found = contact(recorded, drive.result.dims, step)
        if found is None:
            continue
        frac, j = found
        p = poses_between(recorded, step, np.array([frac]))[0]
        x, y, yaw, v = p[0]
        o = p[j]
        ahead = (o[0] - x) * np.cos(yaw) + (o[1] - y) * np.sin(yaw)
        same_way = np.cos(o[2] - yaw) > 0.7
        behind = ahead < 0 and same_way and o[3] > v
        return step, not (behind or (v < STOPPED_MPS and o[3] > STOPPED_MPS))
    return None


def _crosswalk_violation(drive: Drive, s: np.ndarray, T: slice) -> bool:
    """The ego's body on a crosswalk while a pedestrian of it is crossing, having entered after they started."""
    L = drive.ego.L
    for s_in, s_out, cw in drive.ego.crosswalks:
        on = (s + L / 2 > s_in) & (s - L / 2 < s_out)
        if not on.any():
            continue
        entry = int(np.argmax(on))
        for k, crossing in drive.crossing.items():
            if drive.agents[k].crosswalk != cw:
                continue
            c = crossing[T]
            if (c & on).any() and c[: entry + 1].any() and not on[0]:
                return True
    return False


def _longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best


def _ttc_min(drive: Drive, T: slice) -> float:
    """The shortest time to a collision over the drive, every agent and the ego extrapolated at constant
    velocity and heading (steps of dt up to TTC_HORIZON_S; agents behind the ego and steps where it stands do
    not count); capped there."""
    dims, dt = drive.result.dims, drive.dt
    taus = dt * np.arange(0, int(round(TTC_HORIZON_S / dt)) + 1)
    best = TTC_HORIZON_S
    for step in range(T.start, T.stop):
        p = drive.tracks[:, step]
        if p[0, 3] < STOPPED_MPS:  # a standing ego collides with nothing by its own doing
            continue
        x = p[:, 0, None] + np.cos(p[:, 2, None]) * p[:, 3, None] * taus  # (N, tau)
        y = p[:, 1, None] + np.sin(p[:, 2, None]) * p[:, 3, None] * taus
        yaw = np.repeat(p[:, 2, None], len(taus), 1)
        ahead = (p[1:, 0] - p[0, 0]) * np.cos(p[0, 2]) + (p[1:, 1] - p[0, 1]) * np.sin(p[0, 2]) > -dims[0, 0] / 2
        if not ahead.any():
            continue
        ego = box_corners(x[0], y[0], yaw[0], dims[0, 0], dims[0, 1])  # (tau, 4, 2)
        idx = np.nonzero(ahead)[0] + 1
        boxes = box_corners(x[idx], y[idx], yaw[idx], dims[idx, 0, None], dims[idx, 1, None])  # (n, tau, 4, 2)
        hit = convex_overlap(ego[None], boxes).any(0)  # (tau,)
        if hit.any():
            best = min(best, float(taus[int(np.argmax(hit))]))
    return best


def aggregate(rows: list[dict[str, float]], kinds: list[str], cause_kinds: list[list[str]]) -> dict[str, float]:
    """Means (rates for the rules) over scenes, per scenario kind and per cause kind: `closed_loop.<metric>`,
    `closed_loop.<metric>.<scenario kind>` and `closed_loop.<metric>.cause.<cause kind>` (a scene counts for
    every kind of cause the expert had at t = 0)."""
    out: dict[str, float] = {}
    for m in METRICS:
        vals = np.array([r[m] for r in rows])
        out[f"closed_loop.{m}"] = float(vals.mean())
        groups: dict[str, list[int]] = {}
        for i, (k, cs) in enumerate(zip(kinds, cause_kinds)):
            for g in {k, *(f"cause.{c}" for c in cs)}:
                groups.setdefault(g, []).append(i)
        for g, idx in groups.items():
            out[f"closed_loop.{m}.{g}"] = float(vals[idx].mean())
    out["closed_loop.scenes"] = float(len(rows))
    return out
