"""FeatureNet, AgentRNN, PerceptionRNN and the composed driver; build_model maps config to modules.
The variants and the FeatureNet sizes are presets in conf/ (`ablate.config.load(["variant=F"]).model`).
The torch-side names load on first use, so that the configuration (`ablate.models.config`) stays light."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ablate.models.config import FeatureNetConfig, ModelConfig

if TYPE_CHECKING:
    from ablate.models.build import build_model
    from ablate.models.driver import Driver, DriverOutput
    from ablate.models.grid import Grid

__all__ = ["Driver", "DriverOutput", "FeatureNetConfig", "Grid", "ModelConfig", "build_model"]
_LAZY = {"build_model": "ablate.models.build", "Driver": "ablate.models.driver", "DriverOutput": "ablate.models.driver",
         "Grid": "ablate.models.grid"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
