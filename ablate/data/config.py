"""The dataset's configuration: where the caches live, the three splits' seeds, the training-time augmentation.
Composing a config loads this alone, not the cache builder."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

from ablate.world.config import KINDS

SPLITS = ("train", "val", "test")
LOG_KIND = "real"  # a logged scene's kind: a WOMD Scenario carries no scene type
SAMPLE_KINDS = (*KINDS, LOG_KIND)  # a cache's `kind` indexes this: the world's kinds keep their indices
LOG_NA = ("crosswalk_yield", "stuck")  # closed-loop rules log replay cannot judge (ablate/drive/replay.py): n/a
SOURCES = ("world", "womd")  # the procedural world (ablate/world/), the Waymo Open Motion Dataset (ablate/womd/)
OWN_KIND = "own"  # data.recovery.kinds: a scene keeps its seed's own kind


@dataclass
class SplitConfig:
    RANGES: ClassVar[dict[str, str]] = {"seed_start": ">= 0", "n": ">= 1", "departures": "[0, 1]"}
    seed_start: int = 0
    n: int = 256
    # share of the seeds sampled where their expert sets off from rest (ablate/data/cache.py, sample_scene), not
    # at t = 0; training only: validation and test are sampled at t = 0, so that every study's scores compare
    departures: float = 0.0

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
    # the kinds a round's scenes are built as, in turn ("own": the seed's own kind, as the training split has it);
    # empty: every scene its own. [own, parked_cars]: every other scene a parked-cars scene (recipe=recovery_failing: docs/findings.md)
    kinds: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        for k in self.kinds:
            if k != OWN_KIND and k not in KINDS:
                raise ValueError(f"data.recovery.kinds: unknown scenario kind {k!r}; valid: {OWN_KIND}, {', '.join(KINDS)}")

    def kind_of(self, i: int) -> str | None:
        """The kind the i-th scene of a round is built as; None: its seed's own."""
        k = self.kinds[i % len(self.kinds)] if self.kinds else OWN_KIND
        return None if k == OWN_KIND else k

    def round_steps(self, steps: int) -> list[int]:
        """The training step at which each round collects (before training that step)."""
        return [max(1, round(steps * (self.start_frac + (1 - self.start_frac) * r / self.rounds)))
                for r in range(self.rounds)]


@dataclass
class WomdConfig:
    """Where a split's WOMD scenarios come from (`data=womd`, docs/womd.md): its own shards (`train`, `val`, `test`:
    a file, a folder or a glob), or else the shards of `path`, split by a hash of each `scenario_id` (`val_share`
    and `test_share` of them to validation and test, the rest to training). A split takes the first `data.<split>.n`
    scenarios that convert, in the shards' order."""
    RANGES: ClassVar[dict[str, str]] = {"val_share": "[0, 1)", "test_share": "[0, 1)"}
    path: str = ""
    train: str = ""
    val: str = ""
    test: str = ""
    val_share: float = 0.1
    test_share: float = 0.1

    def shards_of(self, split: str) -> str:
        """The shards `split` reads: its own where given, else `path`'s."""
        return getattr(self, split) or self.path

    def by_hash(self, split: str) -> bool:
        """Whether `split` takes only its share of `path`'s scenarios (it has no shards of its own)."""
        return not getattr(self, split)


@dataclass
class DataConfig:
    RANGES: ClassVar[dict[str, str]] = {"workers": ">= 0", "past_dropout": "[0, 1]", "perturb_train": "[0, 1]",
                                        "decision_weight": "> 0"}
    source: str = "world"  # or womd: logged scenes from the Waymo Open Motion Dataset (data=womd, docs/womd.md)
    root: str = "runs/cache"
    workers: int = 0  # 0: every core
    past_dropout: float = 0.0  # ChauffeurNet drops the past-poses channel of a training sample with this probability
    perturb_train: float = 0.0  # share of training samples with a perturbed start ("synthesizing the worst"); val/test never
    # how many times as often a training sample is drawn where the expert's plan departs from constant velocity by
    # more than 1 m (evaluation's decision samples: braking, yielding, nudging, setting off); 1: a plain shuffle
    decision_weight: float = 1.0
    train: SplitConfig = field(default_factory=lambda: SplitConfig(0, 256))
    val: SplitConfig = field(default_factory=lambda: SplitConfig(1_000_000, 64))
    test: SplitConfig = field(default_factory=lambda: SplitConfig(2_000_000, 64))
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    womd: WomdConfig = field(default_factory=WomdConfig)

    @property
    def causes_known(self) -> bool:
        """Whether the samples carry their true causes: the world's do; a log's never do (docs/womd.md)."""
        return self.source == "world"

    def __post_init__(self) -> None:
        if isinstance(self.recovery, dict):
            self.recovery = RecoveryConfig(**self.recovery)
        if isinstance(self.womd, dict):
            self.womd = WomdConfig(**self.womd)
        if self.source not in SOURCES:
            raise ValueError(f"data.source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        if self.source == "womd":
            missing = [s for s in SPLITS if not self.womd.shards_of(s)]
            if missing:
                raise ValueError(f"data=womd needs its shards: set data.womd.path=<a TFRecord shard, a folder of them or "
                                 f"a glob> (or data.womd.{missing[0]}=... for that split)")
            if self.womd.val_share + self.womd.test_share >= 1.0:
                raise ValueError(f"data.womd.val_share + test_share must stay below 1 (training keeps the rest), got "
                                 f"{self.womd.val_share} + {self.womd.test_share}")
            if self.recovery.rounds:
                raise ValueError("data.recovery (DAgger) needs the world's expert to label the states a policy visits; "
                                 "a log has none: set data.recovery.rounds=0 with data=womd")
        for name in SPLITS:
            sp = getattr(self, name)
            if isinstance(sp, dict):
                setattr(self, name, sp := SplitConfig(**sp))
            if sp.n < 1:
                raise ValueError(f"data.{name}.n must be at least 1, got {sp.n}")
            if sp.seed_start < 0:
                raise ValueError(f"data.{name}.seed_start must be >= 0, got {sp.seed_start}")
            if not 0.0 <= sp.departures <= 1.0:
                raise ValueError(f"data.{name}.departures must lie in [0, 1], got {sp.departures}")
            if sp.departures and name != "train":
                raise ValueError(f"data.{name}.departures={sp.departures}: only training samples may be mined for "
                                 f"departures; validation and test stay at t = 0 so that scores compare (set it to 0)")
            if sp.departures and self.source != "world":
                raise ValueError(f"data.{name}.departures needs the world's episodes to mine; a log's samples are "
                                 f"its own (set it to 0 with data=womd)")
        for a, b in ((0, 1), (0, 2), (1, 2)):
            ra, rb = getattr(self, SPLITS[a]).seeds, getattr(self, SPLITS[b]).seeds
            if ra.start < rb.stop and rb.start < ra.stop:
                raise ValueError(f"data.{SPLITS[a]} seeds {ra.start}..{ra.stop - 1} overlap data.{SPLITS[b]} seeds "
                                 f"{rb.start}..{rb.stop - 1}; give the splits disjoint seed_start ranges")
        for k in ("past_dropout", "perturb_train"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"data.{k} must lie in [0, 1], got {getattr(self, k)}")
        if not (self.decision_weight > 0 and math.isfinite(self.decision_weight)):
            raise ValueError(f"data.decision_weight must be a finite weight > 0 (1: every sample alike), got "
                             f"{self.decision_weight}")
        if self.workers < 0:
            raise ValueError(f"data.workers must be >= 0 (0 = every core), got {self.workers}")
