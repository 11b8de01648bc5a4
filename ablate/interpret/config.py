"""What the interpretability pass draws and how much of it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar


@dataclass
class InterpretConfig:
    RANGES: ClassVar[dict[str, str]] = {
        "panel_seed": ">= 0", "per_kind": ">= 1", "episodes": ">= 0", "episode_s": "> 0", "strip_every": ">= 1",
        "counterfactuals": ">= 0", "pairs_shown": ">= 0", "failures": ">= 0", "tile_px": ">= 1",
        "sanity_samples": ">= 0", "deletions": ">= 0"
    }
    enabled: bool = True  # variants without attention skip the pass whatever this says
    panel_seed: int = 3_000_000  # panel scene j of kind i: seed panel_seed + j*100 + i; episode e: + 50 + e
    per_kind: int = 1  # panel scenes per scenario kind
    episodes: int = 2  # drives shown over time (a PNG strip and a GIF each)
    episode_s: float = 4.0
    strip_every: int = 2  # frames between the strip's tiles (the GIF shows every frame)
    counterfactuals: int = 32  # test scenes with a removable cause, re-simulated without it
    pairs_shown: int = 6  # counterfactual pairs in the gallery
    failures: int = 6  # test scenes shown where attention misses the cause or ADE is worst
    tile_px: int = 192  # size of one picture
    sanity_samples: int = 64  # test samples of the model-randomisation sanity check (0: none)
    deletions: int = 24  # test scenes tried for deletion by re-simulation (faithfulness; 0: none)

    def __post_init__(self) -> None:
        for k in ("per_kind", "strip_every", "tile_px"):
            if getattr(self, k) < 1:
                raise ValueError(f"interpret.{k} must be >= 1, got {getattr(self, k)}")
        for k in ("episodes", "counterfactuals", "pairs_shown", "failures", "panel_seed"):
            if getattr(self, k) < 0:
                raise ValueError(f"interpret.{k} must be >= 0, got {getattr(self, k)}")
        if not 0 < self.episode_s <= 10.0:
            raise ValueError(f"interpret.episode_s must lie in (0, 10] s, got {self.episode_s}")
        if self.episodes > 50:
            raise ValueError(f"interpret.episodes must be <= 50, got {self.episodes}")

    @property
    def seeds(self) -> range:
        """Every seed the panel and the episodes may use (kept apart from the training seeds)."""
        return range(self.panel_seed, self.panel_seed + self.per_kind * 100)
