"""A sweep logged through a real MLflow tracking server on PostgreSQL and read back by the report."""

import math
import subprocess
import sys

import pytest

from helpers.services import ROOT, MlflowServer
from helpers.train import TINY, train

from ablate.sweep.table import collect  # noqa: E402
from ablate.tracking import TrackingConfig, open_store  # noqa: E402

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
    out = subprocess.run([sys.executable, "-m", "ablate.sweep.report", "--uri", server.uri, "--root", str(tmp_path / "r"),
                          "--parent", parent.info.run_id], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| A | 1 |" in out.stdout and "| B | 1 |" in out.stdout


def test_a_bare_postgresql_uri_is_refused_with_the_fix():
    res = subprocess.run(["bash", str(ROOT / "scripts" / "mlflow-server.sh")], capture_output=True, text=True, timeout=30,
                         env={"PATH": "/usr/bin:/bin", "ABLATE_DB_URI": "postgresql://u:p@127.0.0.1/x"})
    assert res.returncode == 2 and "postgresql+psycopg2://u:p@127.0.0.1/x" in res.stderr
