"""channels_last on this torch build's CPU: the crash it has (a strided 1x1 convolution's weight gradient with fewer
than 16 input channels) is found before training (a model that has one trains contiguous: tests/test_engine.py),
and the CPU default model trains under it in a subprocess (an abort or a segfault there fails this test instead of
killing pytest) to the contiguous layout's loss."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ablate.config import load
from ablate.engine import channels_last_hazards
from ablate.models import build_model

SCRIPT = r"""
import json, sys, torch
from helpers.models import fake_batch
from ablate.config import load
from ablate.engine import seed_everything, train_step
from ablate.recipe import LossWeights
from ablate.models import build_model

losses = {}
for cl in (False, True):
    seed_everything(0, 1)
    a = load(["variant=F", "model/feature_net=" + sys.argv[1]])
    m = build_model(a.model, a.raster, a.world)
    if cl:
        m = m.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    losses[cl] = [train_step(m, fake_batch(8), opt, LossWeights(), s, channels_last=cl)["loss"] for s in (1, 2, 3)]
print(json.dumps([losses[False], losses[True]]))
"""


def _model(feature_net: str):
    a = load(["variant=F", f"model/feature_net={feature_net}"])
    return build_model(a.model, a.raster, a.world)


def test_the_hazard_is_found():
    hazards = channels_last_hazards(_model("debug"))  # width 8: every strided residual skip of its FeatureNets
    assert "features.stages.0.0.skip.0" in hazards and all(h.endswith("skip.0") for h in hazards)
    assert channels_last_hazards(_model("cpu")) == []  # and so the CPU default trains channels_last (trainer=cpu)


@pytest.mark.slow
def test_the_cpu_default_trains_under_channels_last_to_the_contiguous_loss():
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent)}  # the script imports the tests' helpers
    r = subprocess.run([sys.executable, "-c", SCRIPT, "cpu"], capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, f"exit {r.returncode} (negative: a signal; see benchmarks/channels_last.py)\n{r.stderr[-3000:]}"
    contiguous, channels_last = json.loads(r.stdout.strip().splitlines()[-1])
    for a, b in zip(contiguous, channels_last):
        assert abs(a - b) <= 1e-3 * max(1.0, abs(a)), (contiguous, channels_last)
