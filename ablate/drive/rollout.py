"""Closed loop: a policy drives the ego through a test scene while every other agent reacts to where it really is.

From t = 0, every `world.dt_s`: the model's input is rendered from the *simulated* state, the policy plans, and
the ego follows the plan's waypoint `track_step` steps ahead (an acceleration that reaches its distance along
the plan, pure pursuit for the curvature), bounded as the expert is bounded (acceleration, jerk, curvature and
its rate; `Sim._bounded`, `Lateral.bounded`). Every other vehicle keeps its IDM terms, pedestrians their
crossing logic, lights their schedules. The expert keeps deciding for the ego too, unseen: what would bind it
tells the rules whether the road ahead is free. Drives run in lockstep, so a model plans for all of them in
one batch.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ablate.drive.config import TRACK_STEP
from ablate.raster.render import Renderer, to_ego_frame
from ablate.world.config import WorldConfig
from ablate.world.geometry import box_corners, convex_overlap, points_in_polygon
from ablate.world.map import LIGHT_STATES
from ablate.world.scene import Scene
from ablate.world.sim import Sim, SimResult, smooth_past
from ablate.world.spec import ScenarioSpec

CANVAS_REACH_M = 40.0  # a model's drive redraws its static canvas once the ego is this far from where it was drawn


class Policy(Protocol):
    """Plans for many drives at once: per drive, K waypoints (K, 2) in its ego frame, or None to let the
    world's expert drive that step."""

    name: str

    def plan(self, drives: list[Drive]) -> list[np.ndarray | None]: ...


@dataclass
class Track:
    """Follows one plan for one step: the waypoint `k` steps ahead (ego frame, metres) is reached in k * dt."""

    plan: np.ndarray  # (K, 2)
    k: int
    dt: float

    def command(self, pose: np.ndarray, v: float) -> tuple[float, float]:
        x, y = (float(c) for c in self.plan[self.k - 1])
        t = self.k * self.dt
        dist = math.copysign(math.hypot(x, y), x)  # along the plan, not the chord's projection
        accel = 2.0 * (dist - v * t) / t**2
        d2 = x * x + y * y
        kappa = 2.0 * y / d2 if x > 0.5 else 0.0  # pure pursuit; a plan to stand still keeps the wheel straight
        return accel, kappa


class Drive(Sim):
    """One scene driven closed loop: the warm-up and the past are the expert's, then a policy drives."""

    def __init__(self, spec: ScenarioSpec, cfg: WorldConfig, horizon_s: float, track_step: int = TRACK_STEP,
                 past: ScenarioSpec | None = None) -> None:
        """`past`: the spec whose history up to t = 0 this drive keeps (a counterfactual: every agent both share
        replays that past, so the first input differs from the original's only in the changed element)."""
        super().__init__(spec, cfg, horizon_s)
        self._past = Sim(past, cfg, horizon_s) if past is not None else None
        if self._past is not None:
            self._past.lateral.d = float(self._past.nudges.d_ref(self._past.ego.s)[0])
        T, n = len(self.times), len(self.agents)
        self.track_step = min(track_step, cfg.future_steps)
        self.tracks = np.zeros((n, T, 4))
        self.ego_s_track = np.zeros(T)
        lights = list(self.m.lights.values())
        self._lights = lights
        self.light_states = np.zeros((len(lights), T), dtype=np.int8)
        self.binding: list[list[tuple[str, int]]] = []
        self.crossing = {k: np.zeros(T, dtype=bool) for k in self.ped_s}  # pedestrians on their crosswalk
        self.result = SimResult(self.times, self.now, np.array([a.id for a in self.agents]),
                                [a.type for a in self.agents], np.array([[a.length_m, a.width_m] for a in self.agents]),
                                self.tracks, [l.id for l in lights], self.light_states, self.binding, self.ego.path,
                                self.ego_s_track)
        self._drivable = self.m.drivable_polygons(pad_m=SEAM_M)
        self.end: str | None = None  # why the drive ended early: "collision" or "offroad"
        self.step = 0
        self.lateral.d = float(self.nudges.d_ref(self.ego.s)[0])
        self._poses_now = self._record()
        while self.step < self.now:  # the warm-up and the past: the expert's
            self.act(None)
        if spec.perturb != (0.0, 0.0):  # a perturbed start: the past leads to it, as in the training samples
            smooth_past(self.result, spec.perturb, cfg.past_frames)

    @property
    def done(self) -> bool:
        return self.end is not None or self.step == len(self.times) - 1

    def view(self) -> Scene:
        """The scene as simulated so far, at the current step (its future frames are not there yet)."""
        return Scene(self.spec, self.cfg, self.result, self.step, 0.0)

    def act(self, plan: np.ndarray | None) -> None:
        """Everyone moves one step; the ego follows `plan` (None: the expert drives)."""
        control = None if plan is None else Track(np.asarray(plan, dtype=np.float64), self.track_step, self.dt)
        self.binding.append(self._move(float(self.times[self.step]), self._poses_now, control))
        self.step += 1
        self._poses_now = self._record()
        if self.step > self.now and self.end is None:
            self.end = self._ended()

    def _record(self) -> np.ndarray:
        step, t = self.step, float(self.times[self.step])
        if self._past is not None and step <= self.now:  # as Sim.run does for a counterfactual
            self._copy_state(self._past)
            self._past._tick(step, t)
        poses, self.ego_s_track[step] = self._observe(step, t)
        self.tracks[:, step] = poses
        for k, light in enumerate(self._lights):
            self.light_states[k, step] = LIGHT_STATES.index(light.state(t))
        for k in self.ped_s:
            self.crossing[k][step] = self.ped_crossing.get(k) == "cross"
        return poses

    def _ended(self) -> str | None:
        if contact(self.tracks, self.result.dims, self.step - 1, between_only=True) is not None:
            return "collision"
        if not on_drivable(ego_box(self.tracks[0, self.step], self.result.dims[0] - 2 * OFFROAD_TOL_M),
                           self._drivable).all():
            return "offroad"
        return None


# a corner this close to the road's edge is on it (the lanes' polygons are chords of curves): the box shrunk by
# OFFROAD_TOL_M, each lane widened by SEAM_M (closing the slivers between lanes on a curve), 0.1 m in all
OFFROAD_TOL_M, SEAM_M = 0.05, 0.05


SUBSTEPS = 5  # contact is looked for this many times per step (every 0.04 s at 5 Hz): between the recorded poses too


def contact(tracks: np.ndarray, dims: np.ndarray, step: int, between_only: bool = False) -> tuple[float, int] | None:
    """The first contact of the ego with another agent from `step` to `step + 1` (the last step: at it alone):
    (the fraction of the step, the other's index in `tracks`), or None. Poses between the two recorded ones are
    interpolated (`poses_between`), so a contact shorter than a step, a corner clipped between two samples, is
    not missed. `between_only`: leave `step` itself out (it was checked before)."""
    last = step + 1 >= tracks.shape[1]
    fracs = np.zeros(1) if last else np.arange(1 if between_only else 0, SUBSTEPS + 1) / SUBSTEPS
    if len(tracks) < 2:
        return None
    p = poses_between(tracks, step, fracs)  # (S, N, 4)
    ego = box_corners(p[:, 0, 0], p[:, 0, 1], p[:, 0, 2], dims[0, 0], dims[0, 1])  # (S, 4, 2)
    others = box_corners(p[:, 1:, 0], p[:, 1:, 1], p[:, 1:, 2], dims[1:, 0], dims[1:, 1])  # (S, N - 1, 4, 2)
    hit = convex_overlap(ego[:, None], others)  # (S, N - 1)
    if not hit.any():
        return None
    k, j = np.argwhere(hit)[0]
    return float(fracs[k]), int(j) + 1


def poses_between(tracks: np.ndarray, step: int, fracs: np.ndarray) -> np.ndarray:
    """Every agent's pose (S, N, 4) at each fraction of the way from `step` to `step + 1`: position, heading
    (the short way round) and speed linearly; the last step stays where it is."""
    a = tracks[:, step]
    b = a if step + 1 >= tracks.shape[1] else tracks[:, step + 1]
    delta = b - a
    delta[:, 2] = (delta[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return a[None] + np.asarray(fracs, dtype=np.float64)[:, None, None] * delta[None]


def ego_box(pose: np.ndarray, dims: np.ndarray) -> np.ndarray:
    return box_corners(pose[0], pose[1], pose[2], dims[0], dims[1])


def on_drivable(pts: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """Which points lie on the drivable area (the union of lanes and junction areas)."""
    inside = np.zeros(len(pts), dtype=bool)
    for poly in polygons:
        inside |= points_in_polygon(pts, poly)
    return inside


# ---- policies -----------------------------------------------------------------------------------------------
class Expert:
    """The world's expert: the upper reference (it defines the rules)."""

    name = "expert"

    def plan(self, drives: list[Drive]) -> list[np.ndarray | None]:
        return [None] * len(drives)


def expert_ahead(drive: Drive, steps: int) -> Drive:
    """A copy of `drive` driven on by the expert for `steps` steps: the plan it would make from the state the drive
    is in (its own rules, the same causes). The map and the spec are shared, the dynamic state copied."""
    static = {id(drive.m): drive.m, id(drive.spec): drive.spec, id(drive._drivable): drive._drivable}
    ahead = copy.deepcopy(drive, memo=static)
    for _ in range(steps):
        ahead.act(None)
    return ahead


class TrackedExpert:
    """The expert's plan from every state the drive reaches, followed by the tracker as a model's plan is: what a
    policy that imitated the expert perfectly scores at this preview. A model's failures that this policy shares are
    the controller's; the rest are the model's."""

    name = "tracked"

    def plan(self, drives: list[Drive]) -> list[np.ndarray | None]:
        out: list[np.ndarray | None] = []
        for d in drives:
            K = d.cfg.future_steps
            n = min(K, len(d.times) - 1 - d.step)  # >= 1: a drive at its last step is done
            future = expert_ahead(d, n).tracks[0, d.step + 1 : d.step + 1 + n]
            if n < K:  # past the drive's last step: on at the last pose's speed and heading
                x, y, yaw, v = future[-1]
                t = d.dt * np.arange(1, K - n + 1)
                future = np.concatenate([future, np.stack([x + np.cos(yaw) * v * t, y + np.sin(yaw) * v * t,
                                                           np.full_like(t, yaw), np.full_like(t, v)], 1)])
            out.append(to_ego_frame(d.tracks[0, d.step], future)[:, :2])
        return out


class ConstantVelocity:
    """Keep the current speed and heading: the floor (`metrics.constant_velocity` in closed loop)."""

    name = "cv"

    def plan(self, drives: list[Drive]) -> list[np.ndarray | None]:
        out: list[np.ndarray | None] = []
        for d in drives:
            v, K = float(d.tracks[0, d.step, 3]), d.cfg.future_steps
            t = d.dt * np.arange(1, K + 1)
            out.append(np.stack([v * t, np.zeros(K)], 1))
        return out


class Replay:
    """Replays a fixed world-frame ego track as plans (hand-made trajectories; the expert's own open loop)."""

    name = "replay"

    def __init__(self, tracks: dict[tuple[int, str], np.ndarray]) -> None:
        self.tracks = tracks  # (scene seed, kind) -> (T, 4) world x, y, yaw, v on the drive's time grid

    def plan(self, drives: list[Drive]) -> list[np.ndarray | None]:
        out: list[np.ndarray | None] = []
        for d in drives:
            track, K = self.tracks[d.spec.seed, d.spec.kind], d.cfg.future_steps
            future = track[d.step + 1 : d.step + 1 + K]
            future = np.concatenate([future, np.repeat(track[-1:], K - len(future), 0)]) if len(future) < K else future
            out.append(to_ego_frame(d.tracks[0, d.step], future)[:, :2])
        return out


class ModelPolicy:
    """A trained model: the input rendered from the simulated state, one batched forward pass per step."""

    def __init__(self, name: str, model, raster, channels_last: bool = False) -> None:
        """`channels_last`: the layout the CPU default trains in (only the backward pass of some convolutions
        crashes under it on the CPU, `engine.channels_last_hazards`: inference is safe)."""
        import torch

        if channels_last:
            model = model.to(memory_format=torch.channels_last)
        self.name, self.model, self.raster, self.channels_last = name, model.eval(), raster, channels_last
        self.attention: list[np.ndarray | None] = []  # the last step's attention per drive, (h, w), if any
        self.inputs: list[np.ndarray] = []  # the last step's input per drive, (C, H, W) uint8
        self.render_s = self.model_s = 0.0
        self._renderers: dict[Drive, Renderer] = {}  # per live drive: its static canvas, redrawn when left

    def _render(self, d: Drive):
        view, r = d.view(), self._renderers.get(d)
        if r is None or not r.follow(view):
            r = Renderer(view, self.raster, reach_m=CANVAS_REACH_M)
        self._renderers[d] = r
        return r.render(targets=False)

    def plan(self, drives: list[Drive]) -> list[np.ndarray | None]:
        import torch

        t0 = time.perf_counter()
        rasters = [self._render(d) for d in drives]
        self._renderers = {d: self._renderers[d] for d in drives}
        self.inputs = [r.inputs for r in rasters]
        device = next(self.model.parameters()).device  # a model still training may sit on an accelerator
        x = torch.from_numpy(np.stack(self.inputs)).to(device)
        v = torch.tensor([float(r.ego_past[-1, 3]) for r in rasters], dtype=torch.float32, device=device)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        t1 = time.perf_counter()
        with torch.inference_mode():
            out = self.model(x, v)
        att = out.attention
        self.attention = [None] * len(drives) if att is None else list(att.float().cpu().numpy())
        plans = list(out.waypoints.float().cpu().numpy())
        self.render_s, self.model_s = self.render_s + t1 - t0, self.model_s + time.perf_counter() - t1
        return plans


def run(specs: list[ScenarioSpec], cfg: WorldConfig, policy: Policy, horizon_s: float, track_step: int = TRACK_STEP,
        batch: int = 32, on_step=None, pasts: list[ScenarioSpec] | None = None) -> list[Drive]:
    """Drive every scene to its horizon (or its early end), `batch` scenes in lockstep. `on_step(drives, policy)`,
    where given, sees the batch after every step (the attention over a drive reads it). `pasts`: per scene, the
    spec whose history it keeps (counterfactuals)."""
    keep = pasts if pasts is not None else [None] * len(specs)
    return lockstep([lambda s=s, p=p: Drive(s, cfg, horizon_s, track_step, p) for s, p in zip(specs, keep)], policy,
                    batch, on_step)


def lockstep(makers: list, policy: Policy, batch: int = 32, on_step=None) -> list[Drive]:
    """The drives `makers` make, `batch` at a time, stepped together until each is done: one plan per live drive
    per step (a model's forward pass is batched)."""
    out: list[Drive] = []
    for i in range(0, len(makers), batch):
        drives = [make() for make in makers[i : i + batch]]
        while live := [d for d in drives if not d.done]:
            for d, p in zip(live, policy.plan(live)):
                d.act(p)
            if on_step is not None:
                on_step(live, policy)
        out += drives
    return out
