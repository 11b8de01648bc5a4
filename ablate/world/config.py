"""Typed configuration of the driving world; checked on construction (`__post_init__`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

KINDS = (
    "cruise",
    "curve",
    "lead_vehicle",
    "traffic_light",
    "stop_sign",
    "crosswalk",
    "parked_cars",
    "unprotected_turn",
)


def _range(name: str, r: list[float], lo: float = 0.0) -> None:
    if len(r) != 2 or not (lo < r[0] <= r[1]):
        raise ValueError(f"world.{name} must be [min, max] with {lo} < min <= max, got {list(r)}")


@dataclass
class ExpertConfig:
    """Driver model shared by the ego's expert and every other vehicle (IDM + stop targets)."""
    RANGES: ClassVar[dict[str, str]] = {
        "accel_max_mps2": "> 0", "decel_comfort_mps2": "> 0", "decel_max_mps2": "> 0", "jerk_max_mps3": "> 0",
        "headway_s": ">= 0", "min_gap_m": ">= 0", "stop_line_gap_m": ">= 0", "lateral_accel_max_mps2": "> 0",
        "curvature_max_1pm": "> 0", "curvature_rate_max_1pms": "> 0", "stop_sign_wait_s": ">= 0",
        "nudge_clearance_m": ">= 0", "yield_margin_s": ">= 0"
    }

    accel_max_mps2: float = 1.8  # IDM a
    decel_comfort_mps2: float = 3.0  # yellow-light / crosswalk decision threshold, speed envelope
    decel_max_mps2: float = 6.0  # hard bound on braking
    jerk_max_mps3: float = 15.0
    headway_s: float = 1.3  # IDM T
    min_gap_m: float = 2.0  # IDM s0, bumper to bumper
    stop_line_gap_m: float = 1.0  # where the front bumper comes to rest before a stop line
    lateral_accel_max_mps2: float = 2.5  # curve speed: v <= sqrt(a_lat / kappa)
    curvature_max_1pm: float = 0.2
    curvature_rate_max_1pms: float = 0.3
    stop_sign_wait_s: float = 1.0
    nudge_clearance_m: float = 0.4
    yield_margin_s: float = 2.0


@dataclass
class PerturbConfig:
    """ChauffeurNet's "synthesizing the worst": shift the current pose, label the recovery."""
    RANGES: ClassVar[dict[str, str]] = {"prob": "[0, 1]", "lateral_m": ">= 0", "heading_rad": ">= 0"}

    prob: float = 0.0
    lateral_m: float = 1.0
    heading_rad: float = 0.2

    def __post_init__(self) -> None:
        if not 0.0 <= self.prob <= 1.0:
            raise ValueError(f"world.perturb.prob must lie in [0, 1], got {self.prob}")


@dataclass
class WorldConfig:
    RANGES: ClassVar[dict[str, str]] = {
        "dt_s": "> 0", "past_frames": ">= 1", "future_steps": ">= 1", "warmup_s": ">= 0", "mix_prob": "[0, 1]"
    }
    dt_s: float = 0.2
    past_frames: int = 5  # the current frame included
    future_steps: int = 10  # K
    warmup_s: float = 3.0  # simulated before the oldest past frame so the past is the expert's own
    kinds: list[str] = field(default_factory=lambda: list(KINDS))
    speed_limit_mps: list[float] = field(default_factory=lambda: [8.0, 15.0])
    lane_width_m: list[float] = field(default_factory=lambda: [3.3, 3.8])
    distractor_vehicles: list[int] = field(default_factory=lambda: [2, 6])
    distractor_parked: list[int] = field(default_factory=lambda: [1, 3])
    distractor_pedestrians: list[int] = field(default_factory=lambda: [1, 4])
    mix_prob: float = 0.35  # chance that a scene also carries a second kind (a lead vehicle, a curve)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    perturb: PerturbConfig = field(default_factory=PerturbConfig)

    def __post_init__(self) -> None:
        if isinstance(self.expert, dict):
            self.expert = ExpertConfig(**self.expert)
        if isinstance(self.perturb, dict):
            self.perturb = PerturbConfig(**self.perturb)
        if self.dt_s <= 0:
            raise ValueError(f"world.dt_s must be positive, got {self.dt_s}")
        if self.past_frames < 1 or self.future_steps < 1:
            raise ValueError("world.past_frames and world.future_steps must be >= 1")
        if not self.kinds:
            raise ValueError(f"world.kinds is empty; choose from {', '.join(KINDS)}")
        for k in self.kinds:
            check_kind(k)
        _range("speed_limit_mps", self.speed_limit_mps)
        _range("lane_width_m", self.lane_width_m, lo=2.5)
        for name in ("distractor_vehicles", "distractor_parked", "distractor_pedestrians"):
            r = getattr(self, name)
            if len(r) != 2 or not 0 <= r[0] <= r[1]:
                raise ValueError(f"world.{name} must be [min, max] with 0 <= min <= max, got {list(r)}")

    @property
    def horizon_s(self) -> float:
        return self.future_steps * self.dt_s


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"unknown scenario kind {kind!r}; valid kinds: {', '.join(KINDS)}")
    return kind
