"""The real engines the tests use: PostgreSQL and SLURM started by scripts/services.sh, an MLflow server started
by scripts/mlflow-server.sh. A missing engine fails the test with how to start it, never skips."""

from __future__ import annotations

import os
import socket
import subprocess
import time
import urllib.request
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PG = dict(host="127.0.0.1", port=5432, user="ablate", password="ablate")
START_HINT = "start it with `sudo scripts/services.sh {what}` (`make test` does)"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def postgres_database() -> str:
    """A fresh database on the local PostgreSQL; its name."""
    import psycopg2

    try:
        conn = psycopg2.connect(dbname="postgres", connect_timeout=5, **PG)
    except psycopg2.OperationalError as err:
        pytest.fail(f"PostgreSQL is not reachable on 127.0.0.1:5432 as role ablate ({str(err).strip()}); "
                    + START_HINT.format(what="postgres"))
    name = f"ablate_test_{uuid.uuid4().hex[:8]}"
    conn.autocommit = True
    with conn.cursor() as cur:
        cur.execute(f"CREATE DATABASE {name}")
    conn.close()
    return name


def drop_database(name: str) -> None:
    import psycopg2

    conn = psycopg2.connect(dbname="postgres", connect_timeout=5, **PG)
    conn.autocommit = True
    with conn.cursor() as cur:
        cur.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")
    conn.close()


class MlflowServer:
    """scripts/mlflow-server.sh on a free port, over a fresh PostgreSQL database."""

    def __init__(self, tmp: Path, admin_password: str | None = None, sqlite: bool = False) -> None:
        """admin_password: the basic-auth server (`mlflow-server.sh --auth`), its users in a sqlite file in tmp.
        sqlite: the runs in a sqlite file too (no PostgreSQL needed)."""
        self.admin_password, self.sqlite = admin_password, sqlite
        self.db, self.tmp = (None if sqlite else postgres_database()), tmp
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.log = open(tmp / "server.log", "w")
        self.start_s = self._start()
        print(f"\nMLflow server on PostgreSQL up in {self.start_s:.1f} s")

    def _start(self) -> float:
        db = (f"sqlite:///{self.tmp / 'mlflow.db'}" if self.sqlite
              else f"postgresql+psycopg2://ablate:ablate@127.0.0.1:5432/{self.db}")
        env = {**os.environ, "BIN": str(Path(os.sys.executable).parent), "ABLATE_SERVER_PORT": str(self.port),
               "ABLATE_DB_URI": db, "ABLATE_ARTIFACTS": str(self.tmp / "artifacts"), "ABLATE_SERVER_WORKERS": "1"}
        args = ["bash", str(ROOT / "scripts" / "mlflow-server.sh")]
        if self.admin_password is not None:
            env |= {"ABLATE_ADMIN_PASSWORD": self.admin_password, "ABLATE_AUTH_DB_URI": f"sqlite:///{self.tmp / 'auth.db'}",
                    "ABLATE_AUTH_INI": str(self.tmp / "auth.ini"), "MLFLOW_FLASK_SERVER_SECRET_KEY": "test-secret"}
            args.append("--auth")
        t0 = time.perf_counter()
        self.proc = subprocess.Popen(args, env=env, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = t0 + 120
        while time.perf_counter() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the MLflow server exited {self.proc.returncode}: "
                                   f"{(self.tmp / 'server.log').read_text()[-2000:]}")
            try:
                with urllib.request.urlopen(self.uri + "/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                time.sleep(0.25)
        else:
            raise RuntimeError("the MLflow server did not answer /health within 120 s")
        return time.perf_counter() - t0

    def kill(self) -> None:
        """The server dies (SIGKILL to its process group); its database stays."""
        os.killpg(self.proc.pid, 9)
        self.proc.wait(20)

    def restart(self) -> None:
        """The same server again: the same port and PostgreSQL database."""
        self._start()

    def close(self) -> None:
        os.killpg(self.proc.pid, 15)
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
        self.log.close()
        if self.db is not None:
            drop_database(self.db)
