"""The image builds of tests/docker/test_image.py, started in the background as soon as pytest has collected them
(tests/conftest.py), so that their downloads overlap the rest of the suite; the tests run last and wait for them.
Each build runs once per session, in order: the base (when missing), the CPU image, the same image again without
the layer cache, and the CUDA Dockerfile up to its `deps` stage."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BASE = "localhost/ablate-base:bookworm"
TAG = "localhost/ablate-test:cpu"
AGAIN = TAG + "-again"
CUDA_DEPS = "localhost/ablate-test:cuda-deps"
BUILDS = {  # name -> (command, extra environment)
    "base": (["bash", "scripts/base-image.sh", BASE], {}),
    "cpu": (["bash", "scripts/image.sh", TAG], {}),
    "again": (["bash", "scripts/image.sh", AGAIN], {"NO_CACHE": "1"}),
    "cuda_deps": (["bash", "scripts/image.sh", CUDA_DEPS], {"DOCKERFILE": "docker/Dockerfile.cuda", "TARGET": "deps"}),
}

_done: dict[str, threading.Event] = {name: threading.Event() for name in BUILDS}
_results: dict[str, tuple[subprocess.CompletedProcess, float]] = {}
_lock = threading.Lock()
_started = False
_running: list[subprocess.Popen] = []
_stopping = threading.Event()


def have_base() -> bool:
    return subprocess.run(["buildah", "inspect", "--type", "image", BASE], capture_output=True).returncode == 0


def _run(name: str) -> None:
    cmd, env = BUILDS[name]
    t0 = time.perf_counter()
    if name == "base" and have_base():
        p = subprocess.CompletedProcess(cmd, 0, "base image present\n", "")
    else:  # niced: the suite's own tests keep the cores they need
        proc = subprocess.Popen(["nice", "-n", "10", *cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, cwd=ROOT, env={**os.environ, "BASE": BASE, "TORCH_INDEX": "", **env},
                                start_new_session=True)  # its own process group: stop() ends buildah with it
        _running.append(proc)
        try:
            out, err = proc.communicate(timeout=2400)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            err += "\ntimed out after 2400 s"
        p = subprocess.CompletedProcess(cmd, proc.returncode, out, err)
    _results[name] = (p, time.perf_counter() - t0)
    _done[name].set()


def _all() -> None:
    for name in BUILDS:
        if _stopping.is_set():  # the session ended: leave the rest unbuilt
            _results[name] = (subprocess.CompletedProcess([], -1, "", "the session ended first"), 0.0)
            _done[name].set()
            continue
        _run(name)


def start() -> bool:
    """Start every build in one background thread (once); False where buildah is missing."""
    global _started
    if shutil.which("buildah") is None:
        return False
    with _lock:
        if not _started:
            _started = True
            threading.Thread(target=_all, name="image-builds", daemon=True).start()
    return True


def stop() -> None:
    """At the session's end: a build still running (a run of only some of the image tests) is stopped, and no
    other starts."""
    _stopping.set()
    for proc in _running:
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)


def result(name: str, timeout: float = 3600) -> tuple[subprocess.CompletedProcess, float]:
    """A build's process and its seconds, waiting for it (and starting the builds if nothing has)."""
    start()
    if not _done[name].wait(timeout):
        raise TimeoutError(f"the {name} image build did not finish in {timeout:.0f} s")
    return _results[name]
