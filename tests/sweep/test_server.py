"""A sweep logged through a real MLflow tracking server on PostgreSQL and read back by the report."""

import math
import subprocess
import sys

import pytest

from ablate.report.table import collect  # noqa: E402
from ablate.tracking import TrackingConfig, open_store  # noqa: E402
from helpers.services import ROOT, MlflowServer
from helpers.train import TINY, train

pytestmark = [pytest.mark.slow, pytest.mark.services]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = MlflowServer(tmp_path_factory.mktemp("server"))
    yield srv
    srv.close()


def test_a_sweep_logs_through_the_server_and_the_report_reads_it_back(server, tmp_path):
    res = train(tmp_path, "-m", "variant=A,B", "tracking=server", f"tracking.uri={server.uri}", "interpret.counterfactuals=2",
                "interpret.episodes=1", *TINY, sweep="server")
    assert res.returncode == 0, res.stderr[-3000:]
    assert not (tmp_path / "runs" / "mlflow.db").exists()  # nothing went to a local store
    s = open_store(TrackingConfig(uri=server.uri))
    parent = s.client.search_runs([s.experiment_id], "tags.`ablate.role` = 'sweep'")[0]
    kids = s.client.search_runs([s.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    assert sorted(r.data.tags["ablate.variant"] for r in kids) == ["A", "B"]
    assert all(r.info.status == "FINISHED" for r in kids) and parent.info.status == "FINISHED"
    b = next(r for r in kids if r.data.tags["ablate.variant"] == "B")
    assert {"checkpoint", "interpret", "config.yaml"} <= {a.path for a in s.client.list_artifacts(b.info.run_id)}
    rep = collect(s, parent.info.run_id)
    for r in kids:
        assert math.isclose(rep.rows[r.data.tags["ablate.variant"]]["test.ade"].mean, r.data.metrics["test.ade"])
    out = subprocess.run([sys.executable, "-m", "ablate.report.cli", "--uri", server.uri, "--root", str(tmp_path / "r"),
                          "--parent", parent.info.run_id], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| A | 1 |" in out.stdout and "| B | 1 |" in out.stdout


def test_a_server_that_dies_mid_run_fails_it_in_one_line_and_the_rerun_resumes_without_duplicates(tmp_path):
    """The choice for a dead server: the run fails clearly (exit 2, one line) and the same command, once the server
    is back, resumes it from its snapshot; the steps the server had are not logged twice, and none is missing."""
    import time

    from helpers.process import Running

    srv = MlflowServer(tmp_path)
    try:
        steps = 400  # the server dies a second after the first snapshot (step 20), well before the last step
        args = ["variant=A", *TINY, f"trainer.steps={steps}", f"trainer.eval_every={steps}", "trainer.snapshot_every=20",
                "tracking=server", f"tracking.uri={srv.uri}", "tracking.flush_every=20", "tracking.timeout_s=30",
                f"hydra.run.dir={tmp_path}/job", f"data.root={tmp_path}/cache", "interpret.enabled=false"]
        victim = Running(tmp_path, args)
        s = open_store(TrackingConfig(uri=srv.uri))
        end = time.monotonic() + 600
        while not (tmp_path / "job" / "snapshot.pt").exists() or not s.client.search_runs([s.experiment_id]):
            assert victim.proc.poll() is None and time.monotonic() < end, victim.output[-3000:]
            time.sleep(0.1)
        time.sleep(1.0)
        srv.kill()
        rc = victim.finish(timeout=600)
        errors = [ln for ln in victim.output.splitlines() if ln.startswith("ablate-train: error:")]
        assert rc == 2 and len(errors) == 1 and "stopped taking run" in errors[0], victim.output[-3000:]
        srv.restart()
        again = Running(tmp_path, args)
        assert again.finish(timeout=900) == 0, again.output[-3000:]
        s = open_store(TrackingConfig(uri=srv.uri))
        (run,) = s.client.search_runs([s.experiment_id])
        assert run.info.status == "FINISHED" and run.data.tags.get("ablate.resumed") == "1"
        logged = sorted(m.step for m in s.client.get_metric_history(run.info.run_id, "train.loss"))
        assert logged == list(range(1, steps + 1))  # none lost, none twice
    finally:
        srv.close()


def test_a_bare_postgresql_uri_is_refused_with_the_fix():
    res = subprocess.run(["bash", str(ROOT / "scripts" / "mlflow-server.sh")], capture_output=True, text=True, timeout=30,
                         env={"PATH": "/usr/bin:/bin", "ABLATE_DB_URI": "postgresql://u:p@127.0.0.1/x"})
    assert res.returncode == 2 and "postgresql+psycopg2://u:p@127.0.0.1/x" in res.stderr
