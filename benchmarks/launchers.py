"""Wall time of one 2-variant sweep (A, B; the tests' tiny size) under each launcher, the basic one first, in
one process on this machine; plus the MLflow server's start time. Needs what `make services` starts (SLURM,
PostgreSQL) and the Ray extra; a launcher whose engine is missing is reported as such, not timed.

    python benchmarks/launchers.py
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "sweep"))
TINY = ["trainer=smoke", "trainer.steps=3", "trainer.eval_every=3", "trainer.batch_size=4", "model/feature_net=debug",
        "data.train.n=8", "data.val.n=4", "data.test.n=4", "data.workers=1", "trainer.threads=1",
        "interpret.counterfactuals=2", "interpret.episodes=1"]
RAY = str(Path(sys.executable).parent / "ray")


def sweep(tmp: Path, name: str, *extra: str) -> float:
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "ablate.train", "-m", "variant=A,B", f"data.root={tmp}/cache",
                          f"tracking.root={tmp}/{name}", f"hydra.sweep.dir={tmp}/{name}/sweep", *TINY, *extra],
                         capture_output=True, text=True, cwd=tmp)
    if res.returncode:
        raise RuntimeError(f"{name}: {res.stderr[-1500:]}")
    return time.perf_counter() - t0


def main() -> None:
    from services import MlflowServer, free_port

    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        sweep(tmp, "warm")  # the data cache, once
        base = sweep(tmp, "basic")
        rows.append(("basic", base))
        rows.append(("joblib (2 processes)", sweep(tmp, "joblib", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")))
        rows.append(("submitit_local", sweep(tmp, "sublocal", "hydra/launcher=submitit_local")))
        if shutil.which("sinfo"):
            rows.append(("submitit_slurm (single-node cluster)", sweep(tmp, "slurm", "hydra/launcher=submitit_slurm")))
        else:
            print("submitit_slurm: no SLURM here (make services starts one)")
        port = free_port()
        subprocess.run([RAY, "get-auth-token", "--generate"], check=True, capture_output=True)
        subprocess.run([RAY, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=2",
                        "--include-dashboard=false", "--disable-usage-stats"], check=True, capture_output=True)
        try:
            rows.append(("ray (attached to a local head)", sweep(tmp, "ray", "hydra/launcher=ray",
                                                                 f"hydra.launcher.ray.init.address=127.0.0.1:{port}")))
        finally:
            subprocess.run([RAY, "stop", "--force"], capture_output=True)
        srv = MlflowServer(tmp)
        try:
            rows.append(("basic, logging to the MLflow server", sweep(tmp, "server", "tracking=server",
                                                                      f"tracking.uri={srv.uri}")))
        finally:
            srv.close()
    print("| launcher | 2-variant sweep (s) | vs basic |\n|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.1f} | {t / base:.2f}× |")
    print(f"MLflow server on PostgreSQL: /health answered {srv.start_s:.1f} s after start")


if __name__ == "__main__":
    main()
