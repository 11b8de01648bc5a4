"""Claims as verdicts: true by construction holds, false is contradicted, noise or too few seeds is inconclusive."""

import math

import numpy as np
import pytest

from ablate.sweep.claims import Claim, ClaimsConfig, evaluate_claims, holm, load_config
from ablate.sweep.report import CLAIMS
from ablate.world import KINDS

N = 200  # test scenes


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
                         "decision": kind % 3 == 0}
    return out


def verdict(data, kind="greater", margin=0.0, min_seeds=3, where=None):
    cfg = ClaimsConfig(0.05, min_seeds, [Claim("B worse", "ade", "B", "A", kind, margin, where)])
    return evaluate_claims(data, cfg, KINDS)[0]


def test_a_claim_true_by_construction_holds_and_a_false_one_is_contradicted():
    r = verdict(runs(0.2))
    assert r.verdict == "holds" and math.isclose(r.effect, 0.2, abs_tol=0.03) and r.ci[0] < r.effect < r.ci[1]
    assert verdict(runs(-0.2)).verdict == "contradicted"
    assert verdict(runs(0.2), kind="less").verdict == "contradicted"


def test_pure_noise_is_inconclusive_and_two_seeds_never_hold():
    assert verdict(runs(0.0, seed_noise=0.2)).verdict == "inconclusive"
    r = verdict(runs(0.5, seeds=(0, 1)))
    assert r.verdict == "inconclusive" and "3 needed" in r.note  # a strong effect, but only two seeds
    assert verdict(runs(0.0, seeds=(0, 1), seed_noise=0.3), min_seeds=2).verdict == "inconclusive"


def test_non_inferiority_uses_the_margin():
    assert verdict(runs(0.01, noise=0.01), kind="noninferior", margin=0.1).verdict == "holds"
    assert verdict(runs(0.3, noise=0.01), kind="noninferior", margin=0.1).verdict == "contradicted"


def test_a_subset_pairs_only_its_samples():
    data = runs(0.0)
    for s, x in data["B"].items():
        x["ade"] = x["ade"] + np.where(data["A"][s]["nonroad"], 0.4, 0.0)  # B worse only where the cause is not the road
    r = verdict(data, where="nonroad")
    assert r.verdict == "holds" and r.scenes == N // 2 and math.isclose(r.effect, 0.4, abs_tol=0.03)


def test_holm_matches_a_hand_computation():
    # sorted 0.01, 0.02, 0.04, 0.30 -> x4, x3, x2, x1 = 0.04, 0.06, 0.08, 0.30, monotone
    assert np.allclose(holm([0.04, 0.01, 0.30, 0.02]), [0.08, 0.04, 0.30, 0.06])
    assert np.allclose(holm([0.01, 0.011]), [0.02, 0.02])  # 2 x 0.01 = 0.02; 1 x 0.011 = 0.011 -> max with 0.02
    out = holm([0.01, float("nan")])
    assert out[0] == 0.01 and math.isnan(out[1])


def test_the_shipped_claims_load_and_name_real_variants():
    cfg = load_config(CLAIMS)
    assert len(cfg.claims) >= 15 and cfg.min_seeds >= 3
    assert {c.a for c in cfg.claims} | {c.b for c in cfg.claims} <= set("ABCDEF")


def test_an_unknown_subset_is_refused():
    with pytest.raises(ValueError, match="unknown `where"):
        verdict(runs(0.1), where="tuesday")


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
            data[v][s] |= {"closed_loop_score": base + worse + rng.normal(0, 0.01, n), "closed_loop_kind": kind}

    def claim(where):
        cfg = ClaimsConfig(0.05, 3, [Claim("B worse", "closed_loop_score", "B", "A", "greater", 0.0, where)])
        return evaluate_claims(data, cfg, KINDS)[0]

    r = claim(KINDS[1])
    assert r.verdict == "holds" and r.scenes == len(range(1, n, 3)) and math.isclose(r.effect, 0.3, abs_tol=0.02)
    assert claim(KINDS[0]).verdict == "inconclusive"
    with pytest.raises(ValueError, match="one value per driven scene"):
        claim("nonroad")
