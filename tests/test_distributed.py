"""DDP for real: two CPU processes (gloo) launched by torchrun end with the same weights as one process on the
same global batch, and only rank 0 wrote to MLflow."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from ablate.tracking import TrackingConfig, open_store  # noqa: E402
from helpers.train import TINY

pytestmark = pytest.mark.slow
COMMON = [*TINY, "variant=B", "trainer.steps=4", "trainer.eval_every=4", "trainer.batch_size=4", "trainer.threads=1",
          "interpret.enabled=false",
          # Adam divides by sqrt(v): where a gradient is rounding noise it still moves the weight by ~lr, so one
          # process and two (different summation order) would differ by ~lr there. A large epsilon makes the
          # update proportional to the gradient, and the comparison a float-tolerance one.
          "optim.eps=1.0"]


def _run(tmp: Path, name: str, launcher: list[str], *extra: str):
    cmd = [*launcher, "-m", "ablate.train", f"data.root={tmp}/cache", f"tracking.root={tmp}/{name}",
           f"hydra.run.dir={tmp}/{name}/job", *COMMON, *extra]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    return torch.load(tmp / name / "job" / "model.pt", weights_only=True)


def test_two_gloo_processes_match_one_process_on_the_same_global_batch(tmp_path):
    one = _run(tmp_path, "one", [sys.executable])
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"]
    two = _run(tmp_path, "two", torchrun, "trainer.devices=2")
    for k, a in one.items():
        assert torch.allclose(a, two[k], rtol=1e-5, atol=1e-7), (k, (a - two[k]).abs().max().item())
    s = open_store(TrackingConfig(root=str(tmp_path / "two")))
    runs = s.client.search_runs([s.experiment_id])
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"  # rank 1 logged nothing


def test_ddp_needs_torchrun_and_says_how(tmp_path):
    res = subprocess.run([sys.executable, "-m", "ablate.train", f"data.root={tmp_path}/cache",
                          f"tracking.root={tmp_path}/runs", f"hydra.run.dir={tmp_path}/job", *COMMON, "trainer.devices=2"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=900)
    assert res.returncode == 2
    assert "launch with `torchrun --nnodes=1 --nproc_per_node=2 -m ablate.train ...`" in res.stderr
