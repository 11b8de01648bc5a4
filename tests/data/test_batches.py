"""Training batches drawn by weight (data.decision_weight): decisions drawn as often as their weight says, the plain
shuffle untouched at 1, a restart drawing the same, bad weights refused."""

import numpy as np
import pytest
import torch

from ablate import metrics
from ablate.data.batches import Batches, decision_weights
from ablate.data.config import DataConfig

DT, K, N = 0.2, 10, 40


class Arrays(torch.utils.data.Dataset):
    """A dataset of N samples at 5 m/s, the first quarter braking to a stop (decisions), the rest at constant
    velocity but for a lateral drift of 0.5 m (under the 1-m threshold)."""

    def __init__(self) -> None:
        past = np.zeros((N, 5, 4), np.float32)
        past[:, :, 3] = 5.0
        t = DT * np.arange(1, K + 1)
        future = np.zeros((N, K, 4), np.float32)
        future[:, :, 0] = 5.0 * t
        future[:, :, 1] = 0.05 * np.arange(1, K + 1)
        future[: N // 4, :, 0] = np.minimum(5.0 * t - 2.5 * t**2 / 1.0, 2.5)  # stops within 1 s
        self.arrays = {"ego_past": past, "ego_future": future}

    def __len__(self) -> int:
        return N

    def __getitem__(self, i):
        return {"i": torch.tensor(i)}


def test_a_decision_is_what_evaluation_calls_one():
    ds = Arrays()
    w = decision_weights(ds, DT, 3.0)
    gt = torch.from_numpy(ds.arrays["ego_future"][..., :2])
    cv = metrics.constant_velocity(torch.from_numpy(ds.arrays["ego_past"]), K, DT)
    expected = metrics.decision(gt, cv)
    assert expected.tolist() == [i < N // 4 for i in range(N)]
    assert w.tolist() == [3.0 if d else 1.0 for d in expected.tolist()]


def test_decisions_are_drawn_as_often_as_their_weight_says():
    ds = Arrays()
    bs = Batches(ds, 8, torch.Generator().manual_seed(0), decision_weights(ds, DT, 3.0))
    drawn = torch.cat([next(bs)["i"] for _ in range(500)])
    share = float((drawn < N // 4).float().mean())  # expected 10 * 3 / (10 * 3 + 30) = 0.5, against 0.25 unweighted
    assert 0.45 < share < 0.55, share
    assert bs.epoch > 0 and len(drawn) == 4000


def test_a_weight_of_one_is_the_plain_shuffle():
    ds = Arrays()
    assert decision_weights(ds, DT, 1.0) is None
    order = lambda weights: [next(b)["i"].tolist() for b in [Batches(ds, 8, torch.Generator().manual_seed(3), weights)]
                             for _ in range(12)]
    plain = order(None)
    assert sorted(sum(plain[:5], [])) == list(range(N))  # an epoch is a permutation
    assert order(decision_weights(ds, DT, 1.0)) == plain
    assert order(decision_weights(ds, DT, 3.0)) != plain


def test_a_restored_position_draws_the_same_weighted_batches():
    ds = Arrays()
    w = decision_weights(ds, DT, 4.0)
    straight = Batches(ds, 8, torch.Generator().manual_seed(1), w)
    for _ in range(7):  # into the second epoch
        next(straight)
    state = straight.state()
    ahead = [next(straight)["i"].tolist() for _ in range(6)]
    restarted = Batches(ds, 8, torch.Generator().manual_seed(99), w)
    restarted.restore(state)
    assert [next(restarted)["i"].tolist() for _ in range(6)] == ahead


def test_bad_weights_are_refused():
    ds = Arrays()
    with pytest.raises(ValueError, match=r"one positive weight per sample \(40\), got 3"):
        Batches(ds, 8, torch.Generator(), torch.ones(3, dtype=torch.float64))
    with pytest.raises(ValueError, match="one positive weight per sample"):
        Batches(ds, 8, torch.Generator(), torch.zeros(N, dtype=torch.float64))
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"data.decision_weight must be a finite weight > 0 \(1: every sample alike\)"):
            DataConfig(decision_weight=bad)
