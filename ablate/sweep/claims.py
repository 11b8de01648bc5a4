"""The paper's claims as computed verdicts over a sweep's per-sample test metrics.

Variants share seeds and test scenes, so each claim compares them as paired data: within each seed, the
per-scene differences a - b (scenes where both values are finite), their mean per seed, then the mean of
those per-seed effects. Training randomness is the larger noise (one seed of F gave S/log l 0.05, another
0.41), so the test is across seeds: a one-sample t-test of the per-seed effects against the claim's
boundary (0, or the non-inferiority margin), two-sided, its 95 % interval from Student's t (scipy.stats).
The p-values are Holm-corrected across the claims.

Verdict: with fewer than `min_seeds` seeds shared by both variants, `inconclusive`. Otherwise, when the
corrected p is below `alpha`, `holds` if the effect lies on the claim's side of the boundary and
`contradicted` if on the other; else `inconclusive`. A claim that cannot be decided is never `holds`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

KINDS = ("greater", "less", "noninferior")


@dataclass
class Claim:
    claim: str
    metric: str  # a per-sample test metric: ade, fde, collision_m2, entropy_norm, cause_lift, ...
    a: str
    b: str
    kind: str  # greater: a - b > 0; less: a - b < 0; noninferior: a - b < margin
    margin: float = 0.0
    where: str | None = None  # nonroad, decision, rest, or a scenario kind: only those samples
    family: str = "secondary"
    paper: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"claim {self.claim!r}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")

    @property
    def boundary(self) -> float:
        return self.margin if self.kind == "noninferior" else 0.0

    @property
    def side(self) -> int:
        """+1 when the claim says the effect lies above the boundary, -1 below."""
        return 1 if self.kind == "greater" else -1


@dataclass
class Result:
    claim: Claim
    seeds: list[int]
    per_seed: list[float]  # the mean per-scene difference a - b in each seed
    scenes: int  # paired scenes per seed (the fewest)
    effect: float = float("nan")
    ci: tuple[float, float] = (float("nan"), float("nan"))
    p: float = float("nan")  # uncorrected, two-sided, against the boundary
    p_holm: float = float("nan")
    verdict: str = "inconclusive"
    note: str = ""


@dataclass
class ClaimsConfig:
    alpha: float = 0.05
    min_seeds: int = 3
    claims: list[Claim] = field(default_factory=list)


def load_config(path: Path) -> ClaimsConfig:
    from omegaconf import OmegaConf

    from ablate.config import container

    raw = container(OmegaConf.load(path))
    raw.pop("sesoi", None)
    return ClaimsConfig(raw.get("alpha", 0.05), raw.get("min_seeds", 3), [Claim(**c) for c in raw["claims"]])


def _mask(samples: dict[str, np.ndarray], where: str | None, kinds: tuple[str, ...], metric: str) -> np.ndarray:
    """Which of a metric's values count. A closed-loop metric (closed_loop_*) has one value per driven scene,
    not per test sample: only a scenario kind selects among those (closed_loop_kind)."""
    n = len(samples[metric])
    if where is None:
        return np.ones(n, bool)
    driven = metric.startswith("closed_loop_")
    if where in kinds:
        kind = samples["closed_loop_kind" if driven else "kind"].astype(int)
        return kind == kinds.index(where)
    if where in ("nonroad", "decision", "rest") and driven:
        raise ValueError(f"claims: `where: {where}` selects open-loop test samples; {metric} has one value per "
                         f"driven scene: use a scenario kind ({', '.join(kinds)}) or no `where`")
    if where in ("nonroad", "decision"):
        return samples[where].astype(bool)
    if where == "rest":
        return ~samples["decision"].astype(bool)
    raise ValueError(f"claims: unknown `where: {where}`; valid: nonroad, decision, rest, {', '.join(kinds)}")


def paired_effects(runs: dict[str, dict[int, dict[str, np.ndarray]]], c: Claim,
                   kinds: tuple[str, ...]) -> tuple[list[int], list[float], int]:
    """Per seed shared by a and b: the mean over paired test scenes of a - b."""
    seeds = sorted(set(runs.get(c.a, {})) & set(runs.get(c.b, {})))
    effects, scenes = [], []
    for s in seeds:
        xa, xb = runs[c.a][s], runs[c.b][s]
        if c.metric not in xa or c.metric not in xb:
            continue
        if len(xa[c.metric]) != len(xb[c.metric]):
            raise ValueError(f"claims: {c.a} and {c.b} seed {s} were tested on different splits "
                             f"({len(xa[c.metric])} vs {len(xb[c.metric])} samples); compare runs of one sweep")
        d = xa[c.metric].astype(float) - xb[c.metric].astype(float)
        ok = np.isfinite(d) & _mask(xa, c.where, kinds, c.metric)
        if ok.any():
            effects.append(float(d[ok].mean()))
            scenes.append(int(ok.sum()))
    return seeds[: len(effects)], effects, min(scenes, default=0)


def test(per_seed: list[float], boundary: float) -> tuple[float, tuple[float, float], float]:
    """Mean, 95 % t-interval and two-sided p of the per-seed effects against `boundary`."""
    from scipy import stats

    x = np.asarray(per_seed, float)
    n, mean = len(x), float(x.mean())
    if n < 2:
        return mean, (float("nan"), float("nan")), float("nan")
    se = float(x.std(ddof=1)) / math.sqrt(n)
    q = float(stats.t.ppf(0.975, n - 1))
    if se == 0:  # identical per-seed effects: decided exactly, unless they sit on the boundary
        return mean, (mean, mean), 1.0 if mean == boundary else 0.0
    p = float(2 * stats.t.sf(abs(mean - boundary) / se, n - 1))
    return mean, (mean - q * se, mean + q * se), p


def holm(p: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (NaN stays NaN and does not count)."""
    idx = [i for i, v in enumerate(p) if not math.isnan(v)]
    m, out, running = len(idx), list(p), 0.0
    for rank, i in enumerate(sorted(idx, key=lambda i: p[i])):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


def evaluate_claims(runs: dict[str, dict[int, dict[str, np.ndarray]]], cfg: ClaimsConfig,
                    kinds: tuple[str, ...]) -> list[Result]:
    """runs: variant -> seed -> per-sample test metrics (the arrays `engine.evaluate` keeps)."""
    results = []
    for c in cfg.claims:
        seeds, per_seed, scenes = paired_effects(runs, c, kinds)
        r = Result(c, seeds, per_seed, scenes)
        if per_seed:
            r.effect, r.ci, r.p = test(per_seed, c.boundary)
        results.append(r)
    for r, p in zip(results, holm([r.p for r in results])):
        r.p_holm = p
        if len(r.seeds) < cfg.min_seeds:
            r.note = f"{len(r.seeds)} seed(s) of {r.claim.a} and {r.claim.b}; {cfg.min_seeds} needed"
        elif p < cfg.alpha:
            r.verdict = "holds" if (r.effect - r.claim.boundary) * r.claim.side > 0 else "contradicted"
    return results


def markdown(results: list[Result], cfg: ClaimsConfig) -> str:
    out = ["| claim | metric | effect (a − b) | 95 % CI | p (Holm) | verdict |", "|---|---|---|---|---|---|"]
    for r in results:
        c = r.claim
        metric = f"{c.metric}" + (f" ({c.where})" if c.where else "") + f", {c.a} − {c.b}"
        if c.kind == "noninferior":
            metric += f", margin {c.margin:g}"
        ci = "–" if math.isnan(r.ci[0]) else f"[{r.ci[0]:+.3f}, {r.ci[1]:+.3f}]"
        eff = "–" if math.isnan(r.effect) else f"{r.effect:+.3f}"
        p = "–" if math.isnan(r.p_holm) else f"{r.p_holm:.3g}"
        verdict = f"**{r.verdict}**" + (f" ({r.note})" if r.note else "")
        out.append(f"| {c.claim} | {metric} | {eff} | {ci} | {p} | {verdict} |")
    out += ["", f"Paired by test scene within each seed; a t-test of the per-seed effects across seeds (n − 1 dof) "
            f"against 0 or the margin, Holm-corrected over the {len(results)} claims at α = {cfg.alpha}; fewer than "
            f"{cfg.min_seeds} seeds: inconclusive."]
    return "\n".join(out)
