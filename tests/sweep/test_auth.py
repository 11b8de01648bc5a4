"""The basic-auth MLflow server of `scripts/mlflow-server.sh --auth`: wrong credentials and a user that may only
read are each one line and exit 2, before any job runs (they used to print a traceback and exit 0)."""

import base64
import json
import os
import urllib.request

import pytest

from helpers.services import MlflowServer
from helpers.train import TINY, train

ADMIN = "admin-pass-1234"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = MlflowServer(tmp_path_factory.mktemp("auth"), admin_password=ADMIN, sqlite=True)
    yield srv
    srv.close()


def call(srv, path: str, body: dict, user: str = "admin", password: str = ADMIN) -> dict:
    req = urllib.request.Request(f"{srv.uri}/api/2.0/mlflow/{path}", json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json", "Authorization": "Basic " +
                                          base64.b64encode(f"{user}:{password}".encode()).decode()})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read() or b"{}")


def as_user(monkeypatch, user: str, password: str) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", user)
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", password)


@pytest.mark.slow
def test_wrong_credentials_are_one_line_and_exit_2(server, tmp_path, monkeypatch):
    as_user(monkeypatch, "admin", "not-the-password")
    res = train(tmp_path, "variant=A", *TINY, "tracking=server", f"tracking.uri={server.uri}",
                "tracking.timeout_s=30")  # what a loaded server answers in time: the test is about permissions
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 2 and last.startswith("ablate-train: error: the tracking server") and \
        "refused the credentials" in last, res.stderr[-2000:]
    assert not (tmp_path / "cache").exists()


@pytest.mark.slow
def test_a_user_that_may_only_read_cannot_start_a_sweep_and_is_told_so(server, tmp_path, monkeypatch):
    call(server, "experiments/create", {"name": "ablate"})
    call(server, "users/create", {"username": "reader", "password": "reader-pass-1234"})  # default: READ
    as_user(monkeypatch, "reader", "reader-pass-1234")
    res = train(tmp_path, "-m", "variant=A,B", *TINY, "tracking=server", f"tracking.uri={server.uri}",
                "tracking.timeout_s=30")  # what a loaded server answers in time: the test is about permissions
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 2 and "refused to create the sweep's run" in last and "Permission denied" in last, \
        res.stderr[-2000:]
    assert "Traceback" not in res.stderr
    assert not any((tmp_path / "sweeps" / "s").glob("*/job_status"))  # no job ran
    assert os.environ["MLFLOW_TRACKING_USERNAME"] == "reader"
