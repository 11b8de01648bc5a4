"""Group-sequential boundaries for a study that looks at its claims after every round of seeds.

Each look tests a claim's per-seed effects with a one-sided t-test. Looking again after more seeds would inflate
the error rate, so the claim's level is spent over its looks by a Lan-DeMets spending function of the information
fraction t = n / max_seeds: O'Brien-Fleming type, alpha(t) = 2 - 2 Phi(z_{1 - alpha/2} / sqrt(t)) (little at
the early looks, nearly all at the last), or Pocock type, alpha(t) = alpha ln(1 + (e - 1) t) (about evenly: a
clear effect stops early, at some cost at the last look). `nominal_levels` turns the spent amounts into the nominal
one-sided level each look's p-value is compared with. The t statistics of nested samples have a joint null
distribution that does not depend on the per-seed SD, so it is simulated once per schedule (a fixed-seed Monte
Carlo of `PATHS` studies; its error on a level is about 1/sqrt(PATHS x level) relative) and cached.

A single look at t = 1 spends the whole level: a sweep that is not a study gets the fixed-sample test.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

PATHS = 200_000


SPENDING = ("obf", "pocock")


def spent(alpha: float, t: float, spending: str = "obf") -> float:
    """The level spent by information fraction t (0 < t <= 1), O'Brien-Fleming or Pocock type (Lan & DeMets 1983)."""
    from scipy import stats

    if spending not in SPENDING:
        raise ValueError(f"spending must be one of {', '.join(SPENDING)}, got {spending!r}")
    if t <= 0:
        return 0.0
    t = min(t, 1.0)
    if spending == "pocock":
        return float(alpha * math.log(1 + (math.e - 1) * t))
    return float(2 - 2 * stats.norm.cdf(stats.norm.ppf(1 - alpha / 2) / math.sqrt(t)))


def nominal_levels(alpha: float, ns: tuple[int, ...], n_max: int, spending: str = "obf") -> tuple[float, ...]:
    """The nominal one-sided level at each look of a claim tested with ns[k] seeds at look k (increasing), so that
    the chance of a rejection at any look under the null is alpha: alpha(t_1) at the first look, then at look k the
    p-value threshold under which the paths not yet rejected carry alpha(t_k) - alpha(t_{k-1})."""
    if any(b <= a for a, b in zip(ns, ns[1:])) or (ns and ns[0] < 2):
        raise ValueError(f"a claim's looks need increasing seed counts of at least 2, got {list(ns)}")
    return _levels(round(alpha, 12), tuple(ns), max(n_max, ns[-1] if ns else 1), spending)


@lru_cache(maxsize=4096)
def _levels(alpha: float, ns: tuple[int, ...], n_max: int, spending: str) -> tuple[float, ...]:
    from scipy import stats

    cum = [spent(alpha, n / n_max, spending) for n in ns]
    levels = [cum[0]]  # the first look: the p-value is uniform under the null, no simulation needed
    if len(ns) == 1:
        return tuple(levels)
    rng = np.random.default_rng(20201217)
    x = rng.standard_normal((ns[-1], PATHS)).T  # seed j's draws do not depend on how many seeds follow
    csum, csq = np.cumsum(x, 1), np.cumsum(x * x, 1)
    p = []
    for n in ns:
        mean = csum[:, n - 1] / n
        sd = np.sqrt(np.maximum(csq[:, n - 1] - n * mean**2, 0) / (n - 1))
        p.append(stats.t.sf(mean / (sd / math.sqrt(n)), n - 1))
    alive = p[0] > levels[0]
    for k in range(1, len(ns)):
        target = (cum[k] - cum[k - 1]) * PATHS  # paths to reject at this look
        survivors = np.sort(p[k][alive])
        i = int(math.floor(target))
        level = 0.0 if i < 1 or not len(survivors) else float(survivors[min(i, len(survivors)) - 1])
        levels.append(level)
        alive &= p[k] > level
    return tuple(levels)
