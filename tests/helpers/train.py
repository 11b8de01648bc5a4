"""ablate-train in a subprocess on a tiny config, and the runs it left in the store."""

import subprocess
import sys
from pathlib import Path

from ablate.tracking import TrackingConfig, open_store

TINY = ["trainer=smoke", "trainer.steps=3", "trainer.eval_every=3", "trainer.batch_size=4", "model/feature_net=debug",
        "data.train.n=8", "data.val.n=4", "data.test.n=4", "data.workers=1"]


def train(tmp: Path, *args: str, sweep: str = "s"):
    flags = [a for a in args if a.startswith("-")]
    args = tuple(a for a in args if not a.startswith("-"))
    cmd = [sys.executable, "-m", "ablate.train", *flags, f"data.root={tmp}/cache", f"tracking.root={tmp}/runs",
           f"hydra.sweep.dir={tmp}/sweeps/{sweep}", f"hydra.run.dir={tmp}/single/{sweep}", *args]  # the test's last: it wins
    return subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=1200)  # a hang guard: a loaded machine is slow, not hung


def store(tmp: Path):
    return open_store(TrackingConfig(root=str(tmp / "runs")))


def children(tmp: Path):
    s = store(tmp)
    parents = s.client.search_runs([s.experiment_id], "tags.`ablate.role` = 'sweep'", order_by=["attributes.start_time ASC"])
    return s, parents, [s.client.search_runs([s.experiment_id], f"tags.mlflow.parentRunId = '{p.info.run_id}'") for p in parents]
