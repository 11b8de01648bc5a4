"""ablate: ablation studies of interpretable driving networks."""

__version__ = "0.1.0"
