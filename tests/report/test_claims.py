"""Claims as verdicts with three outcomes: true by construction holds, false or negligible is contradicted, noise or
too few seeds is inconclusive with the seeds it needs; pairs by scene; families; a study's repeated looks."""

import math

import numpy as np
import pytest

from ablate.report import claims as claims_mod
from ablate.report.claims import (
    Claim,
    ClaimsConfig,
    Sesoi,
    evaluate_claims,
    load_config,
    paired_effects,
    power,
    seeds_needed,
)
from ablate.report.render import CLAIMS
from ablate.sweep.decide import plan_round
from ablate.world import KINDS

N = 200  # test scenes
SCENES = np.arange(2_000_000, 2_000_000 + N)
SESOI = {"ade": Sesoi(0.02, "test"), "closed_loop_score": Sesoi(0.05, "test"), "faith_gain_m": Sesoi(0.05, "test")}


def runs(effect: float, seeds=(0, 1, 2), noise: float = 0.1, seed_noise: float = 0.0, rng_seed: int = 0):
    """Variant A and B on the same scenes: B's ADE = A's + effect (+ per-scene noise, + a per-seed shift)."""
    rng = np.random.default_rng(rng_seed)
    base = rng.uniform(0.2, 1.0, N)  # the scenes' difficulty, shared by both variants
    out = {"A": {}, "B": {}}
    for s in seeds:
        kind = np.arange(N) % len(KINDS)
        shift = rng.normal(0, seed_noise)
        for v, d in (("A", 0.0), ("B", effect + shift)):
            out[v][s] = {"ade": base + d + rng.normal(0, noise, N), "kind": kind, "nonroad": kind % 2 == 0,
                         "decision": kind % 3 == 0, "scene": SCENES.copy()}
    return out


def config(kind="greater", margin=0.0, min_seeds=3, where=None, metric="ade", alpha=0.05):
    return ClaimsConfig(alpha, min_seeds, [Claim("B worse", metric, "B", "A", kind, margin, where)], SESOI)


def verdict(data, **kw):
    return evaluate_claims(data, config(**kw), KINDS)[0]


def test_a_claim_true_by_construction_holds_and_a_false_one_is_contradicted_on_the_other_side():
    r = verdict(runs(0.2, seed_noise=0.01))
    assert r.verdict == "holds" and math.isclose(r.effect, 0.2, abs_tol=0.03) and r.ci[0] < r.effect < r.ci[1]
    r = verdict(runs(-0.2, seed_noise=0.01))
    assert (r.verdict, r.how) == ("contradicted", "opposite")
    assert (verdict(runs(0.2, seed_noise=0.01), kind="less").how) == "opposite"


def test_a_negligible_effect_is_contradicted_by_the_equivalence_test():
    """B and A within the SESOI (0.02) of each other, tightly: the TOST settles what no t-test against 0 can."""
    r = verdict(runs(0.002, seed_noise=0.002, noise=0.001))
    assert (r.verdict, r.how) == ("contradicted", "negligible") and r.tests.negligible <= r.level
    assert "**contradicted** (negligible)" in claims_mod.markdown([r], config())


def test_noise_is_inconclusive_and_says_how_many_seeds_would_decide_it():
    r = verdict(runs(0.05, seed_noise=0.05))
    assert r.verdict == "inconclusive" and r.needed is not None and r.needed > len(r.seeds)
    r = verdict(runs(0.5, seeds=(0, 1)))
    assert r.verdict == "inconclusive" and "3 needed" in r.note and not r.tested  # strong, but only two seeds


def test_seeds_needed_matches_the_textbook_and_the_power_never_fails_silently(monkeypatch):
    # one-sided one-sample t-test, d = 1, alpha = 0.05, 80 % power: 8 (e.g. G*Power)
    c = Claim("x", "ade", "B", "A", "greater")
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, 400)
    x = (x - x.mean()) / x.std(ddof=1) + 1.0  # mean 1, sd 1 exactly
    assert seeds_needed(c, list(x), None, 0.05) == 8
    from statsmodels.stats.power import TTestPower

    monkeypatch.setattr(TTestPower, "power", lambda *a, **k: float("nan"))  # scipy's nct at large non-centrality
    assert math.isclose(power(50.0, 12, 0.01), 1.0) and 0.0 < power(0.5, 12, 0.05) < 1.0


def test_non_inferiority_uses_the_margin():
    assert verdict(runs(0.01, noise=0.01, seed_noise=0.001), kind="noninferior", margin=0.1).verdict == "holds"
    r = verdict(runs(0.3, noise=0.01, seed_noise=0.001), kind="noninferior", margin=0.1)
    assert (r.verdict, r.how) == ("contradicted", "opposite")


def test_a_subset_pairs_only_its_samples():
    data = runs(0.0, seed_noise=0.01)
    for s, x in data["B"].items():
        x["ade"] = x["ade"] + np.where(data["A"][s]["nonroad"], 0.4, 0.0)  # B worse only where the cause is not the road
    r = verdict(data, where="nonroad")
    assert r.verdict == "holds" and r.scenes == N // 2 and math.isclose(r.effect, 0.4, abs_tol=0.03)


def test_pairs_are_matched_by_scene_not_by_row():
    """Rotating one run's rows leaves every effect as it was (the rows carry their scenes); runs tested on other
    scenes, or without scene ids, are refused."""
    data = runs(0.0, seed_noise=0.01)
    for s, x in data["B"].items():
        x["ade"] = x["ade"] + np.where(data["A"][s]["nonroad"], 0.4, 0.0)
    before = verdict(data, where="nonroad").effect
    data["B"][1] = {k: np.roll(v, 7) for k, v in data["B"][1].items()}
    assert verdict(data, where="nonroad").effect == pytest.approx(before, abs=1e-12)
    data["B"][1]["scene"] = data["B"][1]["scene"] + 10_000
    with pytest.raises(ValueError, match="different scenes"):
        verdict(data)
    del data["B"][1]["scene"]
    with pytest.raises(ValueError, match="no scene ids"):
        verdict(data)


def test_paired_effects_names_the_right_seeds_and_refuses_an_unknown_metric():
    data = runs(0.1, seeds=(0, 1, 2))
    data["B"][1]["ade"] = np.full(N, np.nan)  # a seed with nothing finite gives no effect
    seeds, effects, _ = paired_effects(data, Claim("x", "ade", "B", "A", "greater"), KINDS)
    assert seeds == [0, 2] and len(effects) == 2
    with pytest.raises(ValueError, match="'adee' is not among the per-sample test metrics"):
        paired_effects(data, Claim("x", "adee", "B", "A", "greater"), KINDS)


@pytest.mark.parametrize("path", [pytest.param(p, marks=[] if p == CLAIMS else pytest.mark.slow)
                                  for p in sorted(CLAIMS.parent.glob("*.yaml"))], ids=lambda p: p.name)
def test_the_shipped_claims_load_in_two_families_with_sesois_and_name_real_rows(path):
    from ablate.config import load
    from ablate.sweep.decide import label_overrides

    cfg = load_config(path)
    assert cfg.claims and cfg.min_seeds >= 3
    for side in {c.a for c in cfg.claims} | {c.b for c in cfg.claims}:  # a variant, or a row whose settings compose
        assert load(label_overrides(side)).seed == 0, side
    fam = cfg.families()
    assert len(fam.get("primary", [])) <= 6 and all(c.paper for c in fam.get("primary", []))
    if path.name != "variance.yaml":  # the paper's claims (and a later study's on top): every one of its 13, and ours
        assert len(cfg.claims) >= 15 and 1 <= len(fam["primary"])
    assert all(v.reason and v.value > 0 for v in cfg.sesoi.values())
    assert all(c.metric in cfg.sesoi for c in cfg.claims if c.kind != "noninferior")
    # every metric a shipped claim names is one the evaluation keeps (a misspelt one would raise in paired_effects)
    from ablate.drive.rules import METRICS

    known = {"ade", "fde", "collision_m2", "entropy_norm", "cause_lift", "cause_hit", "cause_lift_over_baseline",
             "faith_gain_m"} | {f"closed_loop_{m}" for m in METRICS}
    assert {c.metric for c in cfg.claims} <= known


def test_a_later_study_s_claims_extend_the_paper_s_without_changing_them():
    paper, more = load_config(CLAIMS), load_config(CLAIMS.parent / "attention.yaml")
    assert more.claims[: len(paper.claims)] == paper.claims and len(more.claims) > len(paper.claims)
    assert {k: v for k, v in more.sesoi.items() if k in paper.sesoi} == paper.sesoi
    assert (more.alpha, more.min_seeds, more.spending) == (paper.alpha, paper.min_seeds, paper.spending)
    assert all(c.family == "secondary" for c in more.claims[len(paper.claims):])


def test_a_config_that_cannot_be_decided_is_refused():
    with pytest.raises(ValueError, match="at most 6"):
        ClaimsConfig(claims=[Claim(f"c{i}", "ade", "B", "A", "less", family="primary") for i in range(7)], sesoi=SESOI)
    with pytest.raises(ValueError, match="no `sesoi`"):
        ClaimsConfig(claims=[Claim("c", "fde", "B", "A", "less")], sesoi=SESOI)
    with pytest.raises(ValueError, match="family must be"):
        Claim("c", "ade", "B", "A", "less", family="tertiary")


def test_an_unknown_subset_is_refused():
    with pytest.raises(ValueError, match="unknown `where"):
        verdict(runs(0.1), where="tuesday")


def test_holm_within_a_family_passes_a_decided_claims_share_on():
    """Two claims of one family: one clear, one that passes only at the full alpha. Alone in its family the second
    holds at alpha; beside a claim that never decides it would need alpha / 2; beside the clear one it gets alpha
    once that one is decided."""
    rng = np.random.default_rng(3)
    data = {"A": {}, "B": {}, "C": {}, "D": {}}
    for s in range(4):
        zero = np.zeros(N)
        data["A"][s] = {"ade": zero, "scene": SCENES}
        data["B"][s] = {"ade": zero + 1.0 + rng.normal(0, 0.01), "scene": SCENES}  # B - A: clear
        data["D"][s] = {"ade": zero + rng.normal(0, 1.0), "scene": SCENES}  # D - A: noise
    eff = np.array([0.02, 0.03, 0.05, 0.0])  # C - A: one-sided p = 0.048
    for s in range(4):
        data["C"][s] = {"ade": np.zeros(N) + eff[s], "scene": SCENES}
    clear, weak, noise = (Claim("clear", "ade", "B", "A", "greater"), Claim("weak", "ade", "C", "A", "greater"),
                          Claim("noise", "ade", "D", "A", "greater"))
    sesoi = {"ade": Sesoi(1e-4, "tiny")}
    alone = evaluate_claims(data, ClaimsConfig(0.05, 3, [weak], sesoi), KINDS)[0]
    assert alone.verdict == "holds" and alone.tests.holds == pytest.approx(0.0479, abs=1e-3)
    beside_noise = evaluate_claims(data, ClaimsConfig(0.05, 3, [noise, weak], sesoi), KINDS)[1]
    assert beside_noise.verdict == "inconclusive" and beside_noise.level == pytest.approx(0.025)
    beside_clear = evaluate_claims(data, ClaimsConfig(0.05, 3, [clear, weak], sesoi), KINDS)
    assert [r.verdict for r in beside_clear] == ["holds", "holds"]
    other_family = [Claim("noise", "ade", "D", "A", "greater", family="primary"), weak]
    assert evaluate_claims(data, ClaimsConfig(0.05, 3, other_family, sesoi), KINDS)[1].verdict == "holds"


def test_a_closed_loop_claim_per_kind_pairs_the_driven_scenes_of_that_kind():
    """Closed-loop values are one per driven scene (40, not the 200 test samples): `where: <kind>` selects them
    by the driven scenes' own kinds, and an open-loop subset is refused in one line."""
    data, n = runs(0.0), 40
    rng = np.random.default_rng(1)
    for s in data["A"]:
        kind = np.arange(n) % 3  # the driven scenes' kinds: the first three of KINDS
        base = rng.uniform(0, 1, n)
        for v in ("A", "B"):
            worse = np.where(kind == 1, 0.3, 0.0) if v == "B" else 0.0
            data[v][s] |= {"closed_loop_score": base + worse + rng.normal(0, 0.01, n), "closed_loop_kind": kind,
                           "closed_loop_scene": SCENES[:n]}

    def claim(where):
        return evaluate_claims(data, config(metric="closed_loop_score", where=where), KINDS)[0]

    r = claim(KINDS[1])
    assert r.verdict == "holds" and r.scenes == len(range(1, n, 3)) and math.isclose(r.effect, 0.3, abs_tol=0.02)
    assert claim(KINDS[0]).verdict != "holds"
    with pytest.raises(ValueError, match="one value per scene of its own"):
        claim("nonroad")


def test_a_faithfulness_claim_pairs_the_deletion_scenes_and_skips_runs_that_deleted_nothing():
    """Deletion by re-simulation gives one value per scene it could delete in (faith_scene), fewer than the test
    samples and other scenes for each run: they pair on those, and a run without them does not count."""
    data, n = runs(0.0), 12
    rng = np.random.default_rng(2)
    for s in data["A"]:
        for v in ("A", "B"):
            order = rng.permutation(n)  # each run lists its deletion scenes in its own order
            gain = np.where(np.arange(n) % 2 == 0, 0.5, 0.3) + (0.2 if v == "B" else 0.0) + rng.normal(0, 0.01, n)
            data[v][s] |= {"faith_gain_m": gain[order], "faith_scene": SCENES[:n][order], "faith_kind": (np.arange(n) % 3)[order]}
    del data["A"][min(data["A"])]["faith_gain_m"]  # a run that deleted nothing (interpret.deletions=0)
    r = evaluate_claims(data, config(metric="faith_gain_m"), KINDS)[0]
    assert math.isclose(r.effect, 0.2, abs_tol=0.02) and r.scenes == n and len(r.seeds) == len(data["A"]) - 1


def simulate(effect: float, studies: int, sd: float = 1.0, max_seeds: int = 12, per_round: int = 3,
             spending: str = "pocock", sesoi: float = 0.5, rng_seed: int = 0):
    """Studies through the same decision code as `ablate-decide`: evaluate_claims over the looks so far, then
    plan_round for the seeds of the next round, until it plans nothing. Two claims in one family, each with its own
    pair of configurations, per-seed effects ~ N(effect, sd). -> the verdicts of every claim of every study."""
    rng = np.random.default_rng(rng_seed)
    cfg = ClaimsConfig(0.05, 3, [Claim("one", "ade", "B", "A", "greater", family="primary"),
                                 Claim("two", "ade", "D", "C", "greater", family="primary")],
                       {"ade": Sesoi(sesoi, "test")}, spending)
    scene = np.array([0])
    out = []
    for _ in range(studies):
        draws = {v: rng.normal(effect if v in "BD" else 0.0, sd / math.sqrt(2), max_seeds) for v in "ABCD"}
        looks: list = []
        have: dict = {v: [] for v in "ABCD"}
        results = None
        while True:
            target = plan_round(results, have, cfg, max_seeds, per_round)
            if not target:
                break
            for v, seeds in target.items():
                have[v] = sorted(set(have[v]) | set(seeds))
            data = {v: {s: {"ade": np.array([draws[v][s]]), "scene": scene} for s in have[v]} for v in "ABCD"}
            looks.append({v: list(s) for v, s in have.items()})
            results = evaluate_claims(data, cfg, KINDS, looks, max_seeds, needs=False)
        out.append([r.verdict for r in results])
    return out


@pytest.mark.slow
def test_two_thousand_studies_keep_false_holds_at_alpha_and_show_their_power(capsys):
    """Under the null (no effect) a study that adds seeds while claims are undecided holds a claim falsely at most
    alpha of the time (family-wise, within the Monte-Carlo error); with a planted effect of 1 SD per seed the power
    is printed; with a planted effect above the SESOI, contradicting it is as rare as a false holds."""
    n = 2000
    null = simulate(0.0, n)
    false_holds = np.mean([any(v == "holds" for v in s) for s in null])
    se = math.sqrt(0.05 * 0.95 / n)
    planted = simulate(1.0, n, rng_seed=1)
    power_one = np.mean([s[0] == "holds" for s in planted])
    false_contra = np.mean([any(v == "contradicted" for v in s) for s in planted])
    with capsys.disabled():
        print(f"\n{n} studies, pocock, max 12 seeds, 3 per round: false holds under the null {false_holds:.4f} "
              f"(alpha 0.05, MC se {se:.4f}); power at 1 SD {power_one:.3f}; false contradicted at 1 SD "
              f"(SESOI 0.5) {false_contra:.4f}; negligible under the null "
              f"{np.mean([s[0] == 'contradicted' for s in null]):.3f}")
    assert false_holds <= 0.05 + 2 * se
    assert false_contra <= 0.05 + 2 * se
    assert power_one > 0.5  # a 1-SD effect: most studies find it within 12 seeds


def test_a_study_resumed_mid_round_plans_the_same_round():
    """A study stopped mid-round keeps the round's finished runs in its bundle; resumed, it must train what the round
    still lacks, counted from the seeds of the last look, not add a whole round on top of the runs it kept."""
    cfg = ClaimsConfig(0.05, 3, [Claim("one", "ade", "B", "A", "greater", family="primary")], {"ade": Sesoi(0.01, "t")})
    rng = np.random.default_rng(0)
    data = {v: {s: {"ade": np.array([rng.normal()]), "scene": np.array([0])} for s in range(5)} for v in "AB"}
    looked = {"A": [0, 1, 2], "B": [0, 1, 2]}
    results = evaluate_claims(data, cfg, KINDS, [looked], 12, needs=False)
    assert results[0].verdict == "inconclusive" and len(results[0].seeds) == 5
    have = {v: list(range(5)) for v in "AB"}
    assert plan_round(results, have, cfg, 12, 3, looked) == {"A": list(range(6)), "B": list(range(6))}
    assert plan_round(results, have, cfg, 12, 3) == {"A": list(range(8)), "B": list(range(8))}  # counted from 5


def test_a_claim_on_what_a_log_cannot_have_is_n_a_and_leaves_its_family_s_correction():
    """On log data (data.source=womd) the causes are unknown: a cause claim is n/a (never inconclusive for want of
    seeds, never tested), and the other claims of its family are corrected over the claims that were tested."""
    data = runs(0.2, seed_noise=0.01)
    for by_seed in data.values():
        for x in by_seed.values():
            x["cause_lift"] = np.full(N, np.nan)
    cfg = ClaimsConfig(0.05, 3, [Claim("B worse", "ade", "B", "A", "greater"),
                                 Claim("B on the cause", "cause_lift", "B", "A", "greater")],
                       {**SESOI, "cause_lift": Sesoi(0.5, "test")})
    ade, cause = evaluate_claims(data, cfg, KINDS, logs={"A", "B"})
    assert (cause.verdict, cause.tested, cause.seeds) == ("n/a", False, []) and "log data" in cause.note
    assert ade.verdict == "holds" and ade.level == pytest.approx(0.05)  # one claim tested: the whole alpha
    world = evaluate_claims(data, cfg, KINDS)  # the same NaNs from the world: no verdict can be given, no n/a
    assert world[1].verdict == "inconclusive" and world[0].level == pytest.approx(0.025)
    assert "| **n/a** | log data" in claims_mod.markdown([ade, cause], cfg)


def _shifted(shifts):
    """A and B on the same scenes, B's ADE = A's + shifts[seed] exactly (no per-scene noise)."""
    a = runs(0.0, seeds=tuple(range(len(shifts))), noise=0.0)["A"]
    return {"A": a, "B": {s: {**a[s], "ade": a[s]["ade"] + shifts[s]} for s in a}}


def test_the_seeds_needed_take_whichever_outcome_comes_first():
    """An effect a hair inside the SESOI, spread wide: the TOST would need about forever, the t-test of the same
    effect a handful of seeds (here on the claim's side; the report's E − D collision row had it on the other)."""
    r = verdict(_shifted(0.02 - 1e-6 + np.array([-0.03, 0.03, -0.015, 0.015])))
    assert r.verdict == "inconclusive" and r.needed is not None and r.needed < 20


def test_an_effect_on_its_boundary_says_no_number_of_seeds_decides_it_not_that_there_is_no_spread():
    """A non-inferiority claim whose effect sits on its margin, with spread: no n gives the power, the estimate
    passes its cap, and the row says so instead of 'no spread across seeds'."""
    r = verdict(_shifted(0.02 - 1e-12 + np.array([-0.01, 0.01, -0.005, 0.005])), kind="noninferior", margin=0.02)
    assert r.verdict == "inconclusive" and r.needed is None and np.std(r.per_seed) > 0
    row = claims_mod.markdown([r], config(kind="noninferior", margin=0.02))
    assert f"more than {claims_mod.NEEDED_CAP:,} seeds" in row and "no spread" not in row
