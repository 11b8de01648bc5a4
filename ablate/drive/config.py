"""What the closed-loop pass drives, for how long, and whether a sweep's jobs run it after training."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from ablate.world.scene import MAX_EPISODE_S

POLICIES = ("expert", "cv", "idm", "tracked")  # the references; a trained run is named by its run id
REFERENCES = ("expert", "cv", "idm")  # driven beside every run (tracked, the expert's plans through the tracker: on demand)
TRACK_STEP = 5  # the controller's preview, 1 s at 5 Hz: every drive's default (chosen on validation, docs/controller.md)


@dataclass
class ClosedLoopConfig:
    RANGES: ClassVar[dict[str, str]] = {
        "scenes": ">= 1", "horizon_s": "> 0", "track_step": ">= 1", "stuck_s": "> 0", "batch": ">= 1",
        "counterfactuals": ">= 0", "strip_every": ">= 1", "suite_scenes": ">= 1",
        "val_scenes": ">= 0"
    }
    enabled: bool = False  # drive every trained run after its test evaluation (its metrics: closed_loop.*)
    scenes: int = 200  # the first test-split seeds
    horizon_s: float = 8.0  # a scene ends earlier on a collision or when the ego leaves the drivable area
    track_step: int = TRACK_STEP  # the ego follows the plan's waypoint this many steps ahead (docs/controller.md)
    stuck_s: float = 3.0  # standing this long with a free road ahead is "stuck"
    batch: int = 50  # scenes driven in lockstep (one model call per step for all of them)
    references: list[str] = field(default_factory=lambda: list(REFERENCES))  # also driven: closed_loop_ref.<policy>.*
    counterfactuals: int = 20  # of the driven scenes whose cause at t = 0 can be removed, this many are driven without it
    strips: bool = True  # models with attention: a picture strip of the panel scene of every kind, driven
    strip_every: int = 5  # steps between the strip's tiles
    # validation scenes driven at the end of training, whether or not `enabled` (val.closed_loop.*): what a recipe
    # is chosen on, never the test scenes; the studies' experiments set it
    val_scenes: int = 0
    val_every_eval: bool = False  # ... and at every evaluation (trainer.eval_every)
    suites: list[str] = field(default_factory=list)  # stress suites also driven (ablate/drive/suites.py): nudge, ...
    suite_scenes: int = 20  # scenes per suite

    def __post_init__(self) -> None:
        if self.scenes < 1:
            raise ValueError(f"closed_loop.scenes must be >= 1, got {self.scenes}; drive at least one scene")
        if not 0 < self.horizon_s <= MAX_EPISODE_S:
            raise ValueError(f"closed_loop.horizon_s must lie in (0, {MAX_EPISODE_S}] s, got {self.horizon_s}")
        for k in ("track_step", "batch", "strip_every"):
            if getattr(self, k) < 1:
                raise ValueError(f"closed_loop.{k} must be >= 1, got {getattr(self, k)}")
        if self.counterfactuals < 0:
            raise ValueError(f"closed_loop.counterfactuals must be >= 0, got {self.counterfactuals}")
        if self.stuck_s <= 0:
            raise ValueError(f"closed_loop.stuck_s must be positive, got {self.stuck_s}")
        if self.val_scenes < 0:
            raise ValueError(f"closed_loop.val_scenes must be >= 0, got {self.val_scenes}; 0 drives no validation scene")
        if self.suite_scenes < 1:
            raise ValueError(f"closed_loop.suite_scenes must be >= 1, got {self.suite_scenes}")
        from ablate.drive.suites import SuiteError, check

        try:
            check(self.suites)
        except SuiteError as err:
            raise ValueError(f"closed_loop.suites: {err}") from None
        unknown = [r for r in self.references if r not in POLICIES]
        if unknown:
            raise ValueError(f"closed_loop.references: unknown policy {unknown[0]!r}; choose from {', '.join(POLICIES)}")
