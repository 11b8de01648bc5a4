"""Whether a map explains the model, not only whether it lands on the cause.

The model-randomisation sanity check (Adebayo et al., 2018, cascading): the driver's parameter groups are
re-initialised one by one from the output side down (its direct children in reverse order of definition), and
after each the attention maps of the same test inputs are compared with the trained model's by rank correlation
(Spearman's ρ per sample, averaged; `rank_correlation`, which the report also uses for the maps of two seeds). A map that barely changes once every weight is random explains nothing about
what the model learnt: the check passes when ρ, all groups random, is below `SANITY_MAX_RHO`.
"""

from __future__ import annotations

import copy

import numpy as np
from scipy import stats

SANITY_MAX_RHO = 0.5  # all weights random, the maps must rank the cells differently than this


def rank_correlation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spearman's ρ between each pair of maps: (N, h, w) x2 -> (N,). Two constant maps rank alike (1); a
    constant map against one that is not shares no ranking (0)."""
    ra = stats.rankdata(a.reshape(len(a), -1), axis=1)
    rb = stats.rankdata(b.reshape(len(b), -1), axis=1)
    ra, rb = ra - ra.mean(1, keepdims=True), rb - rb.mean(1, keepdims=True)
    va, vb = (ra**2).sum(1), (rb**2).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = (ra * rb).sum(1) / np.sqrt(va * vb)
    return np.where((va > 0) & (vb > 0), rho, np.where((va == 0) & (vb == 0), 1.0, 0.0))


def _reinit(module) -> None:
    for m in module.modules():
        if hasattr(m, "reset_parameters"):
            m.reset_parameters()


def sanity(model, maps_of, seed: int = 0) -> dict[str, float]:
    """The cascading check. `maps_of(model)` -> the attention maps (N, h, w) of a fixed set of inputs.
    -> test.sanity_rho.<group> after each group is randomised (output side first), test.sanity_rho (all of them)
    and test.sanity_pass (1: the maps changed enough)."""
    import torch

    trained = maps_of(model)
    rand = copy.deepcopy(model)
    out: dict[str, float] = {}
    groups = [name for name, child in rand.named_children() if any(True for _ in child.parameters())]
    torch.manual_seed(seed)
    rho = float("nan")
    for name in reversed(groups):
        _reinit(getattr(rand, name))
        for p in rand.parameters(recurse=False):  # the driver's own parameters go with its last group
            if name == groups[0]:
                torch.nn.init.normal_(p)
        rho = float(rank_correlation(trained, maps_of(rand)).mean())
        out[f"test.sanity_rho.{name}"] = rho
    out["test.sanity_rho"] = rho
    out["test.sanity_pass"] = float(rho < SANITY_MAX_RHO)
    return out
