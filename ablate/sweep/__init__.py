"""Sweeps: run identity, Hydra callbacks, the comparison report."""
