"""The paper's claims as computed verdicts over per-sample test metrics, with three outcomes.

Variants share seeds and test scenes, so each claim compares them as paired data: within each seed, the
per-scene differences a - b matched on the scene's world seed (runs tested on different scenes are refused),
their mean per seed. Training randomness is the larger noise, so the unit is the seed: the per-seed effects are
tested across seeds with Student t (scipy.stats, statsmodels), each one-sided at the claim's level:

- `holds`: the effect lies on the claim's side of its boundary (0, or the non-inferiority margin);
- `contradicted`: significant on the other side ("opposite"), or negligible: a TOST shows |effect| below the
  metric's smallest effect of interest (`sesoi`; "negligible"; greater/less claims only). Either test rejects
  "the effect is on the claim's side by at least the SESOI" at the claim's level, so the two together are one
  level-alpha test of it: a claim is never both wrongly held and wrongly contradicted.
- `inconclusive`: neither. The row then says how many seeds would decide it (80 % power at the observed per-seed
  SD: at the observed effect, or for a TOST when it lies within the SESOI) and what they cost.

Claims come in families (primary: the paper's headline, at most six; secondary: the rest), each corrected within
itself by Holm: a family's undecided claims share its alpha equally, and a decided claim's share passes to the
others. A study that adds seeds looks again after each round (`looks`); each claim's level is then spent over its
looks (`ablate.report.sequential`, O'Brien-Fleming type), which keeps the error rate under repeated looks
(Maurer & Bretz 2013: Holm's reallocation with group-sequential boundaries). A decided claim stays decided.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ablate.report.sequential import SPENDING, nominal_levels

log = logging.getLogger("ablate.claims")

KINDS = ("greater", "less", "noninferior")
FAMILIES = ("primary", "secondary")
MAX_PRIMARY = 6
POWER = 0.8  # the power the seeds-needed estimate asks for
NEEDED_CAP = 100_000  # seeds beyond this: "never" (the effect sits on the boundary it is tested against)


@dataclass
class Sesoi:
    value: float
    reason: str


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
    paper: str = ""  # the sentence of the paper it tests

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"claim {self.claim!r}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.family not in FAMILIES:
            raise ValueError(f"claim {self.claim!r}: family must be one of {', '.join(FAMILIES)}, got {self.family!r}")

    @property
    def boundary(self) -> float:
        return self.margin if self.kind == "noninferior" else 0.0

    @property
    def side(self) -> int:
        """+1 when the claim says the effect lies above the boundary, -1 below."""
        return 1 if self.kind == "greater" else -1


@dataclass
class Tests:
    """One-sided p-values of one look: holds, the opposite side, negligible (TOST; NaN where it does not apply)."""

    holds: float
    opposite: float
    negligible: float = float("nan")


@dataclass
class Result:
    claim: Claim
    seeds: list[int]
    per_seed: list[float]  # the mean per-scene difference a - b in each seed
    scenes: int  # paired scenes per seed (the fewest)
    effect: float = float("nan")
    ci: tuple[float, float] = (float("nan"), float("nan"))  # 95 % t-interval over all seeds
    tests: Tests | None = None  # at the deciding look, else at the last
    verdict: str = "inconclusive"
    how: str = ""  # contradicted: "opposite" or "negligible"
    level: float = float("nan")  # the nominal one-sided level its last test faced
    decided_at: int = 0  # seeds at the deciding look
    needed: int | None = None  # undecided: seeds that would give POWER (None: cannot tell, or never)
    cost_cpu_min: float = float("nan")  # ... and the CPU-minutes of the seeds still missing
    note: str = ""

    @property
    def tested(self) -> bool:
        return self.tests is not None


@dataclass
class ClaimsConfig:
    alpha: float = 0.05
    min_seeds: int = 3
    claims: list[Claim] = field(default_factory=list)
    sesoi: dict[str, Sesoi] = field(default_factory=dict)
    spending: str = "obf"  # how a study spends each claim's level over its looks (ablate.report.sequential)

    def __post_init__(self) -> None:
        if self.spending not in SPENDING:
            raise ValueError(f"claims: spending must be one of {', '.join(SPENDING)}, got {self.spending!r}")
        if self.min_seeds < 2:
            raise ValueError(f"claims: min_seeds must be >= 2 (a t-test needs a spread), got {self.min_seeds}")
        for k, v in self.sesoi.items():
            if not (math.isfinite(v.value) and v.value > 0):
                raise ValueError(f"claims: sesoi.{k} must be a positive number in the metric's units, got {v.value}")
        primary = [c for c in self.claims if c.family == "primary"]
        if len(primary) > MAX_PRIMARY:
            raise ValueError(f"claims: {len(primary)} claims in the primary family; at most {MAX_PRIMARY} (the "
                             "headline findings), the rest go to `family: secondary`")
        for c in self.claims:
            if c.kind != "noninferior" and c.metric not in self.sesoi:
                raise ValueError(f"claim {c.claim!r}: metric {c.metric!r} has no `sesoi` (its smallest effect of "
                                 f"interest, in its units, with a reason); add it under `sesoi:` in conf/claims/")

    def negligible_below(self, c: Claim) -> float | None:
        """The SESOI a claim's equivalence test uses; None for a non-inferiority claim (its margin says it all)."""
        return self.sesoi[c.metric].value if c.kind != "noninferior" and c.metric in self.sesoi else None

    def families(self) -> dict[str, list[Claim]]:
        return {f: [c for c in self.claims if c.family == f] for f in FAMILIES if any(c.family == f for c in self.claims)}


def load_config(path: Path) -> ClaimsConfig:
    from omegaconf import OmegaConf

    from ablate.config import container

    raw = container(OmegaConf.load(path))
    if "extends" in raw:  # another file's settings, sesoi and claims, this file's added (a later study's claims)
        base = container(OmegaConf.load(Path(path).parent / raw.pop("extends")))
        raw = {**base, **{k: v for k, v in raw.items() if k not in ("sesoi", "claims")},
               "sesoi": {**(base.get("sesoi") or {}), **(raw.get("sesoi") or {})},
               "claims": list(base["claims"]) + list(raw.get("claims") or [])}
    sesoi = {k: Sesoi(float(v["value"]), str(v["reason"])) for k, v in (raw.get("sesoi") or {}).items()}
    return ClaimsConfig(raw.get("alpha", 0.05), raw.get("min_seeds", 3), [Claim(**c) for c in raw["claims"]], sesoi,
                        raw.get("spending", "obf"))


# metrics with scenes of their own, not one value per test sample: prefix -> (their scene ids, their kinds)
OWN_SCENES = {"closed_loop_": ("closed_loop_scene", "closed_loop_kind"),  # one per driven scene
              "faith_": ("faith_scene", "faith_kind")}  # one per scene of deletion by re-simulation


def own_scenes(metric: str) -> tuple[str, str] | None:
    return next((keys for prefix, keys in OWN_SCENES.items() if metric.startswith(prefix)), None)


def _mask(samples: dict[str, np.ndarray], where: str | None, kinds: tuple[str, ...], metric: str) -> np.ndarray:
    """Which of a metric's values count. A metric with scenes of its own (OWN_SCENES: the closed loop's, the
    deletions') has one value per such scene, not per test sample: only a scenario kind selects among those."""
    n = len(samples[metric])
    if where is None:
        return np.ones(n, bool)
    own = own_scenes(metric)
    driven = own is not None
    if where in kinds:
        kind = samples[own[1] if own is not None else "kind"].astype(int)
        return kind == kinds.index(where)
    if where in ("nonroad", "decision", "rest") and driven:
        raise ValueError(f"claims: `where: {where}` selects open-loop test samples; {metric} has one value per "
                         f"scene of its own: use a scenario kind ({', '.join(kinds)}) or no `where`")
    if where in ("nonroad", "decision"):
        return samples[where].astype(bool)
    if where == "rest":
        return ~samples["decision"].astype(bool)
    raise ValueError(f"claims: unknown `where: {where}`; valid: nonroad, decision, rest, {', '.join(kinds)}")


def _aligned(c: Claim, s: int, xa: dict[str, np.ndarray], xb: dict[str, np.ndarray], key: str) -> np.ndarray:
    """The index into b's rows of each of a's rows, matched on the scene's world seed."""
    ia, ib = (np.asarray(x[key]).astype(np.int64) for x in (xa, xb))
    if len(np.unique(ia)) != len(ia) or len(np.unique(ib)) != len(ib):
        raise ValueError(f"claims: a run of {c.a} or {c.b} seed {s} repeats a scene in `{key}`; its samples are corrupt")
    if len(ia) != len(ib) or not np.array_equal(np.sort(ia), np.sort(ib)):
        raise ValueError(f"claims: {c.a} and {c.b} seed {s} were tested on different scenes ({len(ia)} vs {len(ib)}, "
                         f"{len(np.setdiff1d(ia, ib))} of {c.a}'s not in {c.b}'s); compare runs of one test split")
    order = np.argsort(ib)
    return order[np.searchsorted(ib[order], ia)]


def paired_effects(runs: dict[str, dict[int, dict[str, np.ndarray]]], c: Claim,
                   kinds: tuple[str, ...]) -> tuple[list[int], list[float], int]:
    """Per seed shared by a and b: the mean over paired test scenes (matched on their scene seed) of a - b.
    -> (the seeds that gave an effect, their effects, the fewest paired scenes)."""
    own = own_scenes(c.metric)
    driven = own is not None
    key = own[0] if own is not None else "scene"
    out, effects, scenes = [], [], []
    for s in sorted(set(runs.get(c.a, {})) & set(runs.get(c.b, {}))):
        xa, xb = runs[c.a][s], runs[c.b][s]
        lacking = [v for v, x in ((c.a, xa), (c.b, xb)) if c.metric not in x]
        if lacking and driven:
            continue  # that run did not drive (closed_loop.enabled=false) or delete (interpret.deletions=0)
        if lacking:
            raise ValueError(f"claims: {c.claim!r}: metric {c.metric!r} is not among the per-sample test metrics of "
                             f"{lacking[0]} seed {s} ({', '.join(sorted(k for k in xa if not k.startswith('closed_loop_')))})"
                             "; fix `metric:` in conf/claims/")
        for v, x in ((c.a, xa), (c.b, xb)):
            if key not in x:
                raise ValueError(f"claims: {v} seed {s} has no scene ids (`{key}`): it was trained before its samples "
                                 "carried them; retrain it (force=true) to pair it by scene")
        idx = _aligned(c, s, xa, xb, key)
        d = xa[c.metric].astype(float) - xb[c.metric].astype(float)[idx]
        ok = np.isfinite(d) & _mask(xa, c.where, kinds, c.metric)
        if ok.any():
            out.append(s)
            effects.append(float(d[ok].mean()))
            scenes.append(int(ok.sum()))
    return out, effects, min(scenes, default=0)


def interval(per_seed: list[float]) -> tuple[float, tuple[float, float]]:
    """Mean and 95 % t-interval of the per-seed effects."""
    from scipy import stats

    x = np.asarray(per_seed, float)
    mean = float(x.mean()) if len(x) else float("nan")
    if len(x) < 2:
        return mean, (float("nan"), float("nan"))
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=mean, scale=stats.sem(x)) if x.std() > 0 else (mean, mean)
    return mean, (float(lo), float(hi))


def tests(per_seed: list[float], c: Claim, sesoi: float | None) -> Tests:
    """The one-sided p-values of the claim's three outcomes at one look (scipy's t-test, statsmodels' TOST)."""
    from scipy import stats
    from statsmodels.stats.weightstats import DescrStatsW

    x = np.asarray(per_seed, float)
    if x.std() == 0:  # identical per-seed effects: decided exactly, unless they sit on a boundary
        m = float(x[0])
        holds = 0.0 if (m - c.boundary) * c.side > 0 else 1.0
        neg = (0.0 if abs(m) < sesoi else 1.0) if sesoi is not None else float("nan")
        return Tests(holds, 0.0 if (m - c.boundary) * c.side < 0 else 1.0, neg)
    holds = float(stats.ttest_1samp(x, c.boundary, alternative="greater" if c.side > 0 else "less").pvalue)
    opposite = 1.0 - holds  # the same t statistic against the other tail (the t distribution is continuous)
    neg = float(DescrStatsW(x).ttost_mean(-sesoi, sesoi)[0]) if sesoi is not None else float("nan")
    return Tests(holds, opposite, neg)


def outcome(t: Tests, level: float) -> tuple[str, str]:
    if t.opposite <= level:
        return "contradicted", "opposite"
    if t.negligible <= level:  # NaN compares False
        return "contradicted", "negligible"
    if t.holds <= level:
        return "holds", ""
    return "inconclusive", ""


def power(effect_size: float, n: int, level: float) -> float:
    """The power of a one-sided one-sample t-test (statsmodels). scipy's noncentral t has returned NaN at large
    non-centrality: a NaN falls back to the normal approximation there, which is exact enough where it happens."""
    from scipy import stats
    from statsmodels.stats.power import TTestPower

    p = float(TTestPower().power(effect_size=effect_size, nobs=n, alpha=level, alternative="larger"))
    if not math.isfinite(p):
        p = float(stats.norm.cdf(effect_size * math.sqrt(n) - stats.norm.ppf(1 - level)))
        log.debug("noncentral t gave NaN at d=%g, n=%d; normal approximation %.4f", effect_size, n, p)
    if not math.isfinite(p):
        raise ValueError(f"the power at effect size {effect_size}, {n} seeds, level {level} is not a number")
    return p


def seeds_needed(c: Claim, per_seed: list[float], sesoi: float | None, level: float, cap: int = NEEDED_CAP) -> int | None:
    """Seeds for POWER at the observed per-seed SD, by whichever outcome comes first: the t-test of the observed
    effect against the claim's boundary (holds on its side, contradicted on the other) or, when the effect lies
    within the SESOI, the TOST that shows it negligible. None: no spread yet, or never (past `cap` either way)."""
    x = np.asarray(per_seed, float)
    if len(x) < 2 or not x.std(ddof=1) > 0:
        return None
    sd, mean = float(x.std(ddof=1)), float(x.mean())
    routes = []
    d = abs(mean - c.boundary) / sd
    if d > 0:
        routes.append(lambda n: power(d, n, level))
    if sesoi is not None and abs(mean) < sesoi:  # both one-sided tests of the TOST must pass
        d_hi, d_lo = (sesoi - mean) / sd, (sesoi + mean) / sd
        routes.append(lambda n: power(d_hi, n, level) + power(d_lo, n, level) - 1)
    found = [n for n in (_first_n(f, cap) for f in routes) if n is not None]
    return min(found) if found else None


def _first_n(f, cap: int) -> int | None:
    """The least n >= 2 with f(n) >= POWER (f grows with n): double, then bisect; None past cap."""
    lo, hi = 2, 2
    while f(hi) < POWER:
        lo, hi = hi, hi * 2
        if hi > cap:
            return None
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (mid + 1, hi) if f(mid) < POWER else (lo, mid)
    return lo


def evaluate_claims(runs: dict[str, dict[int, dict[str, np.ndarray]]], cfg: ClaimsConfig, kinds: tuple[str, ...],
                    looks: list[dict[str, list[int]]] | None = None, max_seeds: int | None = None,
                    cpu_min: dict[str, float] | None = None, needs: bool = True,
                    logs: set[str] | frozenset[str] = frozenset()) -> list[Result]:
    """runs: configuration -> seed -> per-sample test metrics (the arrays `engine.evaluate` keeps).
    looks: the seeds each configuration had at each look of a study, in order (None: one look at every seed);
    max_seeds: the study's most seeds per claim (its information fraction's denominator; None: the seeds
    there are). cpu_min: the CPU-minutes of one run of each configuration, for the cost of the seeds missing.
    needs: estimate the seeds an undecided claim needs (off: the verdicts alone, as a simulation wants them).
    logs: the configurations trained and tested on logs (data.source=womd): a claim on a metric that needs the
    world (true causes, counterfactuals, deletions, the closed loop; table.needs_world) of one of them is `n/a`,
    untested and outside its family's correction."""
    from ablate.report.table import needs_world

    effects = {}
    na = {c.claim for c in cfg.claims if needs_world(c.metric) and (c.a in logs or c.b in logs)}
    for c in cfg.claims:
        seeds, per_seed, scenes = paired_effects(runs, c, kinds) if c.claim not in na else ([], [], 0)
        effects[c.claim] = (dict(zip(seeds, per_seed)), scenes)
    if looks is None:
        looks = [{k: sorted(v) for k, v in runs.items()}]
    results = {c.claim: Result(c, sorted(effects[c.claim][0]), [effects[c.claim][0][s] for s in sorted(effects[c.claim][0])],
                               effects[c.claim][1]) for c in cfg.claims}
    history: dict[str, list[int]] = {c.claim: [] for c in cfg.claims}
    for name in na:
        results[name].verdict, results[name].note = "n/a", "log data (data.source=womd): no known causes, no world to change or drive in"

    def at_look(c: Claim, look: dict[str, list[int]]) -> list[float]:
        got = effects[c.claim][0]
        return [got[s] for s in sorted(set(look.get(c.a, ())) & set(look.get(c.b, ())) & set(got))]

    for look in looks:
        fresh = set()
        for c in cfg.claims:
            n = len(at_look(c, look))
            if n >= cfg.min_seeds and (not history[c.claim] or n > history[c.claim][-1]):
                history[c.claim].append(n)
                fresh.add(c.claim)
        for members in cfg.families().values():
            while True:  # Holm: the undecided share alpha; a decision passes its share on
                undecided = [c for c in members if results[c.claim].verdict == "inconclusive"]
                level, changed = cfg.alpha / max(1, len(undecided)), False
                for c in undecided:
                    r = results[c.claim]
                    if c.claim not in fresh:  # no new seeds since its last look: nothing new to test
                        continue
                    x = at_look(c, look)
                    ns = tuple(history[c.claim])
                    r.level = nominal_levels(level, ns, max(max_seeds or ns[-1], ns[-1]), cfg.spending)[-1]
                    r.tests = tests(x, c, cfg.negligible_below(c))
                    r.verdict, r.how = outcome(r.tests, r.level)
                    if r.verdict != "inconclusive":
                        r.decided_at, changed = len(x), True
                if not changed:
                    break
    for members in cfg.families().values():
        undecided = [c for c in members if results[c.claim].verdict == "inconclusive"]
        for c in members:
            r = results[c.claim]
            r.effect, r.ci = interval(r.per_seed) if r.per_seed else (float("nan"), r.ci)
            if r.verdict != "inconclusive":
                continue
            if len(r.seeds) < cfg.min_seeds:
                r.note = f"{len(r.seeds)} seed(s) of {c.a} and {c.b}; {cfg.min_seeds} needed"
            if not needs:
                continue
            r.needed = seeds_needed(c, r.per_seed, cfg.negligible_below(c), cfg.alpha / max(1, len(undecided)))
            if r.needed is not None and cpu_min and c.a in cpu_min and c.b in cpu_min:
                r.cost_cpu_min = max(0, r.needed - len(r.seeds)) * (cpu_min[c.a] + cpu_min[c.b])
    return [results[c.claim] for c in cfg.claims]


def _needs(r: Result) -> str:
    if r.verdict == "n/a":
        return r.note
    if r.verdict != "inconclusive":
        return f"at {r.decided_at} seeds"
    if r.needed is None:
        if r.note:
            return r.note
        if len(r.per_seed) >= 2 and np.std(r.per_seed) > 0:  # seeds_needed passed its cap, or d is 0
            return f"more than {NEEDED_CAP:,} seeds: the effect sits on its boundary (the SESOI or the margin)"
        return "cannot tell yet (no spread across seeds)"
    more = max(0, r.needed - len(r.seeds))
    cost = "" if math.isnan(r.cost_cpu_min) else f", {r.cost_cpu_min / 60:.1f} CPU-h"
    return f"needs ≈ {r.needed} seeds ({more} more{cost})"


def markdown(results: list[Result], cfg: ClaimsConfig, study: str = "") -> str:
    """The claims table: family, claim, metric, seeds, effect and interval, verdict, when it was decided or what
    deciding it would take; a footer with the correction actually applied in each family."""
    out = ["| family | claim | metric | seeds | effect (a − b) | 95 % CI | verdict | decided / to decide |",
           "|---|---|---|---|---|---|---|---|"]
    for r in results:
        c = r.claim
        metric = f"{c.metric}" + (f" ({c.where})" if c.where else "") + f", {c.a} − {c.b}"
        if c.kind == "noninferior":
            metric += f", margin {c.margin:g}"
        elif c.metric in cfg.sesoi:
            metric += f", SESOI {cfg.sesoi[c.metric].value:g}"
        ci = "–" if math.isnan(r.ci[0]) else f"[{r.ci[0]:+.3f}, {r.ci[1]:+.3f}]"
        eff = "–" if math.isnan(r.effect) else f"{r.effect:+.3f}"
        verdict = f"**{r.verdict}**" + (f" ({r.how})" if r.how else "")
        out.append(f"| {c.family} | {c.claim} | {metric} | {len(r.seeds)} | {eff} | {ci} | {verdict} | {_needs(r)} |")
    tested = {f: sum(1 for r in results if r.claim.family == f and r.tested) for f in cfg.families()}
    families = "; ".join(f"{f}: {tested[f]} of {len(m)} claims tested" for f, m in cfg.families().items())
    out += ["", f"Paired by test scene within each seed; one-sided t-tests of the per-seed effects across seeds "
            f"(n − 1 dof): holds against 0 or the margin, contradicted on the other side or negligible (TOST within "
            f"the SESOI). Holm within each family at α = {cfg.alpha} ({families}); fewer than {cfg.min_seeds} seeds: "
            f"not tested.{study} Seeds needed: {POWER:.0%} power at the observed per-seed SD, at the family's Holm "
            "level, as a fixed-sample estimate; CPU-h from the runs' own wall times."]
    return "\n".join(out)


def sesoi_table(cfg: ClaimsConfig) -> str:
    out = ["| metric | SESOI | why |", "|---|---|---|"]
    out += [f"| {k} | {v.value:g} | {v.reason} |" for k, v in cfg.sesoi.items()]
    return "\n".join(out)
