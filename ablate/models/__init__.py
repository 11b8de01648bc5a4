"""FeatureNet, AgentRNN, PerceptionRNN and the composed driver; build_model maps config to modules."""

from ablate.models.build import build_model
from ablate.models.config import FEATURE_NETS, VARIANTS, FeatureNetConfig, ModelConfig, variant
from ablate.models.driver import Driver, DriverOutput
from ablate.models.grid import Grid

__all__ = ["FEATURE_NETS", "VARIANTS", "Driver", "DriverOutput", "FeatureNetConfig", "Grid", "ModelConfig",
           "build_model", "variant"]
