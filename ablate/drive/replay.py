"""Closed loop on a log: log replay, non-reactive (as Waymax's and nuPlan's non-reactive modes are).

The other agents follow their logged tracks whatever the ego does; the signals keep their logged states. The ego's
past is its logged past; from t = 0 a policy drives it through the same vehicle model and bounds as in the world
(`Drive`), or, with no plan (the `Expert` policy), it keeps to its logged track: the log is the expert, the yardstick
of progress. The same rules judge the drive (`rules.judge`) where the log carries what they need: collisions and
time to collision against the logged agents, off-road against the lanes' area, red lights and stop signs from the
logged signals and signs, speeding where a lane has a limit. What a log cannot tell is `NaN` (n/a), never zero:
yielding at a crosswalk (no pedestrian says it is crossing) and being stuck (nothing says whether the road ahead
was free).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ablate.data.config import LOG_NA
from ablate.drive.config import TRACK_STEP
from ablate.drive.rollout import SEAM_M, Drive, Policy, Track, lockstep
from ablate.world.config import WorldConfig
from ablate.world.scene import Scene
from ablate.world.sim import Sim, SimResult


class LogDrive(Drive):
    """One logged scene driven closed loop against its log. `scene` must carry the log's frames up to the
    horizon (`womd.convert.to_scene(..., future_s=horizon_s)`)."""

    def __init__(self, scene: Scene, cfg: WorldConfig, horizon_s: float, track_step: int = TRACK_STEP) -> None:
        cfg = dataclasses.replace(cfg, warmup_s=0.0)  # the past is the log's: its first frame starts the drive
        self.log, self.full_spec = scene.sim, scene.spec
        Sim.__init__(self, dataclasses.replace(scene.spec, agents=[]), cfg, horizon_s)  # the ego's vehicle alone
        T, n = len(self.times), len(self.log.ids)
        if self.now != scene.index or T > self.log.tracks.shape[1]:
            raise ValueError(f"scene {scene.seed}: the log has {self.log.tracks.shape[1] - scene.index - 1} frames "
                             f"after t = 0, a {horizon_s:g}-s drive needs {T - self.now - 1}; convert it with "
                             f"future_s >= {horizon_s:g}")
        self._past = None
        self.track_step = min(track_step, cfg.future_steps)
        self.tracks = np.zeros((n, T, 4))
        self.ego_s_track = np.zeros(T)
        self._lights = []
        self.light_states = self.log.light_states[:, :T].copy()
        self.binding = []
        self.crossing = {}  # no pedestrian of a log says it is crossing
        self.result = SimResult(self.times, self.now, self.log.ids, self.log.types, self.log.dims, self.tracks,
                                list(self.log.light_ids), self.light_states, self.binding, self.ego.path,
                                self.ego_s_track)
        self._drivable = self.m.drivable_polygons(pad_m=SEAM_M)
        self.end = None
        self.step = 0
        self._on_log = True  # the ego is where its log has it (the past; the expert's drive throughout)
        self._follow_log(0)
        self._poses_now = self._record()
        while self.step < self.now:  # the past: the log's
            self.act(None)

    def view(self) -> Scene:
        return Scene(self.full_spec, self.cfg, self.result, self.step, 0.0)

    def _follow_log(self, step: int) -> None:
        """Put the ego's vehicle state where the log has it at `step` (arc length, offset and heading error on its
        route, speed, acceleration), so that a policy taking over drives on from there."""
        x, y, yaw, v = self.log.tracks[0, step]
        s, d = self.ego.path.project(np.array([[x, y]]))
        self.ego.s, self.lateral.d = float(s[0]), float(d[0])
        self.lateral.psi = (yaw - self.ego.path.pose(self.ego.s)[2] + math.pi) % (2 * math.pi) - math.pi
        self.lateral.kappa_cmd = 0.0
        self.ego.a = (v - self.ego.v) / self.dt if step else 0.0
        self.ego.v = float(v)

    def act(self, plan: np.ndarray | None) -> None:
        """Every logged agent moves to its next logged pose; the ego follows `plan`, or with None its log."""
        self._on_log = plan is None
        if plan is None:
            self.binding.append([])
            self.step += 1
            self._follow_log(self.step)
        else:
            control = Track(np.asarray(plan, dtype=np.float64), self.track_step, self.dt)
            self.binding.append(self._move(float(self.times[self.step]), self._poses_now[:1], control))
            self.step += 1
        self._poses_now = self._record()
        if self.step > self.now and self.end is None:
            self.end = self._ended()

    def _record(self) -> np.ndarray:
        step = self.step
        poses = self.log.tracks[:, step].copy()
        if not self._on_log:
            poses[0] = self._poses(float(self.times[step]))[0]
        self.ego_s_track[step] = self.ego.s
        self.tracks[:, step] = poses
        return poses


def replay(logs: list[Scene], cfg: WorldConfig, policy: Policy, horizon_s: float, track_step: int = TRACK_STEP,
           batch: int = 32, on_step=None) -> list[Drive]:
    """Drive every logged scene to its horizon (or its early end), `batch` in lockstep, as `rollout.run` does."""
    return lockstep([lambda s=s: LogDrive(s, cfg, horizon_s, track_step) for s in logs], policy, batch, on_step)


def judge_log(drive: Drive, reference: Drive, stuck_s: float = 3.0) -> dict[str, float]:
    """`rules.judge`, with what a log cannot tell n/a (LOG_NA)."""
    from ablate.drive.rules import judge

    out = judge(drive, reference, stuck_s)
    out.update({k: float("nan") for k in LOG_NA})
    return out
