"""FeatureNet, AgentRNN, PerceptionRNN and the composed driver; build_model maps config to modules.
The variants and the FeatureNet sizes are presets in conf/ (`ablate.config.load(["variant=F"]).model`)."""

from ablate.models.build import build_model
from ablate.models.config import FeatureNetConfig, ModelConfig
from ablate.models.driver import Driver, DriverOutput
from ablate.models.grid import Grid

__all__ = ["Driver", "DriverOutput", "FeatureNetConfig", "Grid", "ModelConfig", "build_model"]
