"""trainer.compile: a compiled step computes the eager step's loss, and a second process reuses the compiled graphs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = str(Path(__file__).resolve().parent)  # the script imports the tests' helpers
SCRIPT = r"""
import json, sys, torch
from torch._dynamo.utils import counters
from helpers.models import SMALL, fake_batch
from ablate.engine import compiled, seed_everything, train_step
from ablate.recipe import LossWeights
from ablate.config import model_config
from ablate.models import build_model
from ablate.raster import RasterConfig
from ablate.world import WorldConfig

def make():
    seed_everything(0, 1)
    m = build_model(model_config("B", *SMALL), RasterConfig(), WorldConfig())
    return m, torch.optim.Adam(m.parameters(), lr=1e-3)

batch = fake_batch()
eager, opt_e = make()
compiled_model, opt_c = make()
fn = compiled(compiled_model)
losses = [(train_step(eager, batch, opt_e, LossWeights(), s)["loss"], train_step(fn, batch, opt_c, LossWeights(), s)["loss"])
          for s in (1, 2)]
print(json.dumps({"losses": losses, "hit": counters["inductor"]["fxgraph_cache_hit"],
                  "miss": counters["inductor"]["fxgraph_cache_miss"]}))
"""


def _run(cache) -> dict:
    env = {"TORCHINDUCTOR_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "PYTHONPATH": TESTS,
           "TORCHINDUCTOR_FX_GRAPH_CACHE": "1"}
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_compiled_step_matches_eager_and_a_warm_start_reuses_the_cache(tmp_path):
    cold = _run(tmp_path)
    for eager, compiled in cold["losses"]:
        assert abs(eager - compiled) <= 1e-4 * max(1.0, abs(eager)), cold["losses"]
    assert cold["miss"] > 0  # a fresh cache compiles
    warm = _run(tmp_path)
    assert warm["hit"] >= cold["miss"] and warm["miss"] == 0, (cold, warm)  # every graph came from the cache
