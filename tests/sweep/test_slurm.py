"""Sweeps on a real single-node SLURM cluster through hydra-submitit-launcher (started by scripts/services.sh):
the runs land in MLflow, and a job preempted mid-training is requeued, resumes its own run from its snapshot
and ends FINISHED, with no duplicate run."""

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ablate.tracking import TrackingConfig, open_store  # noqa: E402
from helpers.services import START_HINT
from helpers.train import TINY, children, train

pytestmark = [pytest.mark.slow, pytest.mark.services]


@pytest.fixture(scope="module", autouse=True)
def cluster():
    if not shutil.which("sinfo"):
        pytest.fail("SLURM is not installed; " + START_HINT.format(what="slurm"))
    res = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
    if res.returncode or not any(s in res.stdout for s in ("idle", "mix", "alloc")):
        pytest.fail(f"no SLURM node is up ({(res.stderr or res.stdout).strip()}); " + START_HINT.format(what="slurm"))


def test_a_sweep_through_submitit_slurm_logs_its_runs(tmp_path):
    t0 = time.perf_counter()
    res = train(tmp_path, "-m", "variant=A,B", "hydra/launcher=submitit_slurm", "trainer.threads=1",
                "interpret.counterfactuals=2", "interpret.episodes=1", *TINY, sweep="slurm")
    print(f"\n2-variant sweep through submitit_slurm: {time.perf_counter() - t0:.1f} s")
    assert res.returncode == 0, res.stderr[-3000:]
    _, parents, kids = children(tmp_path)
    assert sorted(r.data.tags["ablate.variant"] for r in kids[0]) == ["A", "B"]
    assert all(r.info.status == "FINISHED" for r in kids[0]) and parents[0].info.status == "FINISHED"
    assert list((tmp_path / "sweeps" / "slurm" / ".submitit").iterdir())  # it went through sbatch
    assert all((tmp_path / "sweeps" / "slurm" / str(j) / "mlflow_run_id").is_file() for j in (0, 1))


def _slurm_id(sweep: Path, job: int) -> str | None:
    """The SLURM id of a sweep's job: `<array>_<job>`, or a plain id when submitit submitted a single job."""
    folders = [d.name for d in (sweep / ".submitit").iterdir() if d.is_dir()]
    return next((f for f in folders if f.endswith(f"_{job}")), None) or next((f for f in folders if f.isdigit()), None)


def _state(job: str) -> str:
    return subprocess.run(["squeue", "-h", "-j", job, "-o", "%T"], capture_output=True, text=True).stdout.strip()


def test_a_preempted_job_is_requeued_and_resumes_its_run(tmp_path):
    sweep = tmp_path / "sweeps" / "preempt"
    cmd = [sys.executable, "-m", "ablate.train", "-m", f"data.root={tmp_path}/cache", f"tracking.root={tmp_path}/runs",
           f"hydra.sweep.dir={sweep}", "variant=B", "hydra/launcher=submitit_slurm", *TINY, "trainer.threads=1",
           "trainer.steps=200", "trainer.eval_every=200", "trainer.snapshot_every=20", "interpret.enabled=false"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 600
        while not (sweep / "0" / "snapshot.pt").exists():  # the job is training and has a snapshot
            assert proc.poll() is None and time.monotonic() < deadline, "the job never wrote a snapshot"
            time.sleep(0.05)
        job = _slurm_id(sweep, 0)
        run_id = (sweep / "0" / "mlflow_run_id").read_text().strip()
        t_kill = time.perf_counter()
        subprocess.run(["scancel", "--signal=USR2", job], check=True)  # what SLURM sends before preempting
        s = open_store(TrackingConfig(root=str(tmp_path / "runs")))
        released = False
        while s.client.get_run(run_id).data.tags.get("ablate.resumed") != "1":
            if not released and _state(job) == "PENDING":  # requeued; SLURM holds it ~2 min, release it now
                released = subprocess.run(["scontrol", "update", f"JobId={job}", "StartTime=now"]).returncode == 0
            assert proc.poll() is None and time.monotonic() < deadline, "the job did not resume"
            time.sleep(0.2)
        print(f"\npreempted job {job} resumed its run after {time.perf_counter() - t_kill:.1f} s")
        out, _ = proc.communicate(timeout=900)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out[-3000:]
    _, parents, kids = children(tmp_path)
    assert [r.data.tags["ablate.variant"] for r in kids[0]] == ["B"]  # one run: no duplicate
    b = kids[0][0]
    assert b.info.run_id == run_id and b.info.status == "FINISHED" and "ablate.error" not in b.data.tags
    steps = [m.step for m in s.client.get_metric_history(run_id, "train.loss")]
    assert steps.count(1) == 1 and max(steps) == 200  # resumed from the snapshot, not started over
    assert parents[0].info.status == "FINISHED"
