"""`make ui` (scripts/ui.sh): the address it prints answers at once, on a real MLflow UI over a real store."""

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow  # the MLflow UI's cold start: up to a minute
def test_make_ui_prints_its_address_only_once_the_server_answers(tmp_path):
    from ablate.tracking import TrackingConfig, open_store

    open_store(TrackingConfig(root=str(tmp_path / "runs")))  # a real store, with the experiment 'ablate'
    port = 5600 + os.getpid() % 300
    env = {**os.environ, "BIN": str(Path(sys.executable).parent), "ABLATE_UI_PORT": str(port)}
    proc = subprocess.Popen(["bash", str(ROOT / "scripts" / "ui.sh")], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        end = time.monotonic() + 180
        address = None
        assert proc.stdout is not None
        while address is None and time.monotonic() < end:
            line = proc.stdout.readline()
            if not line:
                break
            if m := re.search(r"(http://127\.0\.0\.1:\d+/)#/experiments/\d+/runs", line):
                address = m.group(1)
        assert address == f"http://127.0.0.1:{port}/", "no address printed"
        with urllib.request.urlopen(address, timeout=5) as r:  # at once: no retry, no "connection refused"
            assert r.status == 200
    finally:  # Ctrl-C, as a user stops it; a server slow to shut down on busy cores is then killed, not waited on
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)


def test_make_ui_without_a_store_says_what_to_run(tmp_path):
    env = {**os.environ, "BIN": str(Path(sys.executable).parent)}
    r = subprocess.run(["bash", str(ROOT / "scripts" / "ui.sh")], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert r.returncode == 2 and "run `make smoke`" in r.stderr and r.stdout == ""
