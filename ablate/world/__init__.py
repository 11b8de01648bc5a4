"""The procedural driving world: maps, agents, the rule-based expert and the causes of its plans."""

from ablate.world.config import KINDS, ExpertConfig, PerturbConfig, WorldConfig
from ablate.world.scene import CAUSE_KINDS, Cause, Scene, episode, generate

__all__ = ["KINDS", "CAUSE_KINDS", "Cause", "ExpertConfig", "PerturbConfig", "Scene", "WorldConfig", "episode", "generate"]
