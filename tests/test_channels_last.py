"""channels_last on this torch build's CPU: the driver's training step runs in a subprocess (an abort or a segfault
there fails this test instead of killing pytest) and computes the contiguous layout's loss."""

import json
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, sys, torch
sys.path.insert(0, "tests")
from models.test_models import fake_batch
from ablate.config import load
from ablate.engine import seed_everything, train_step
from ablate.losses import LossWeights
from ablate.models import build_model

losses = {}
for cl in (False, True):
    seed_everything(0, 2)
    a = load(["variant=F", "model/feature_net=debug"])
    m = build_model(a.model, a.raster, a.world)
    if cl:
        m = m.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    losses[cl] = [train_step(m, fake_batch(8), opt, LossWeights(), s, channels_last=cl)["loss"] for s in (1, 2, 3)]
print(json.dumps([losses[False], losses[True]]))
"""


@pytest.mark.slow
def test_a_channels_last_training_step_runs_and_matches_the_contiguous_one():
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"exit {r.returncode} (negative: a signal; see benchmarks/channels_last.py)\n{r.stderr[-3000:]}"
    contiguous, channels_last = json.loads(r.stdout.strip().splitlines()[-1])
    for a, b in zip(contiguous, channels_last):
        assert abs(a - b) <= 1e-3 * max(1.0, abs(a)), (contiguous, channels_last)
