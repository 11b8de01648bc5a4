"""The dataset's configuration: where the caches live, the three splits' seeds, the training-time augmentation.
Composing a config loads this alone, not the cache builder."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

SPLITS = ("train", "val", "test")


@dataclass
class SplitConfig:
    RANGES: ClassVar[dict[str, str]] = {"seed_start": ">= 0", "n": ">= 1"}
    seed_start: int = 0
    n: int = 256

    @property
    def seeds(self) -> range:
        return range(self.seed_start, self.seed_start + self.n)


@dataclass
class RecoveryConfig:
    """Expert-labelled recovery data (DAgger): in rounds during training, the current policy drives training
    scenes closed loop, the states it visits are recorded, each is labelled with the plan the expert would make from
    there, and the samples join training (ablate/drive/recovery.py)."""
    RANGES: ClassVar[dict[str, str]] = {"rounds": ">= 0", "scenes": ">= 1", "horizon_s": "> 0", "record_every": ">= 1",
                                        "share": "[0, 1]", "start_frac": "[0, 1)"}
    rounds: int = 0  # 0: off
    scenes: int = 32  # training-split scenes the policy drives per round (the next ones each round)
    horizon_s: float = 6.0  # how long each is driven
    record_every: int = 2  # a visited state is recorded every this many steps of a drive
    share: float = 0.25  # of every training batch once a round's samples exist
    start_frac: float = 0.5  # the first round at this fraction of training; the others evenly from there to the end

    def round_steps(self, steps: int) -> list[int]:
        """The training step at which each round collects (before training that step)."""
        return [max(1, round(steps * (self.start_frac + (1 - self.start_frac) * r / self.rounds)))
                for r in range(self.rounds)]


@dataclass
class DataConfig:
    RANGES: ClassVar[dict[str, str]] = {"workers": ">= 0", "past_dropout": "[0, 1]", "perturb_train": "[0, 1]"}
    root: str = "runs/cache"
    workers: int = 0  # 0: every core
    past_dropout: float = 0.0  # ChauffeurNet drops the past-poses channel of a training sample with this probability
    perturb_train: float = 0.0  # share of training samples with a perturbed start ("synthesizing the worst"); val/test never
    train: SplitConfig = field(default_factory=lambda: SplitConfig(0, 256))
    val: SplitConfig = field(default_factory=lambda: SplitConfig(1_000_000, 64))
    test: SplitConfig = field(default_factory=lambda: SplitConfig(2_000_000, 64))
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)

    def __post_init__(self) -> None:
        if isinstance(self.recovery, dict):
            self.recovery = RecoveryConfig(**self.recovery)
        for name in SPLITS:
            sp = getattr(self, name)
            if isinstance(sp, dict):
                setattr(self, name, sp := SplitConfig(**sp))
            if sp.n < 1:
                raise ValueError(f"data.{name}.n must be at least 1, got {sp.n}")
            if sp.seed_start < 0:
                raise ValueError(f"data.{name}.seed_start must be >= 0, got {sp.seed_start}")
        for a, b in ((0, 1), (0, 2), (1, 2)):
            ra, rb = getattr(self, SPLITS[a]).seeds, getattr(self, SPLITS[b]).seeds
            if ra.start < rb.stop and rb.start < ra.stop:
                raise ValueError(f"data.{SPLITS[a]} seeds {ra.start}..{ra.stop - 1} overlap data.{SPLITS[b]} seeds "
                                 f"{rb.start}..{rb.stop - 1}; give the splits disjoint seed_start ranges")
        for k in ("past_dropout", "perturb_train"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"data.{k} must lie in [0, 1], got {getattr(self, k)}")
        if self.workers < 0:
            raise ValueError(f"data.workers must be >= 0 (0 = every core), got {self.workers}")
