"""A sweep through hydra-ray-launcher attached by address to a running Ray head (started here on 127.0.0.1):
the path hydra-ray-launcher 1.2.2 breaks by passing object_store_memory, worked around in ablate.sweep.launchers."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers.services import free_port
from helpers.train import TINY, children, train

pytestmark = [pytest.mark.slow, pytest.mark.services]
RAY = str(Path(sys.executable).parent / "ray")


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    if not Path(RAY).exists():
        pytest.fail("ray is not installed in this environment: pip install -e '.[dev]' (make test does)")
    port = free_port()
    subprocess.run([RAY, "get-auth-token", "--generate"], check=True, capture_output=True)  # Ray's token auth is on
    t0 = time.perf_counter()
    res = subprocess.run([RAY, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=2",
                          "--include-dashboard=false", "--disable-usage-stats"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    print(f"\nRay head up in {time.perf_counter() - t0:.1f} s")
    yield f"127.0.0.1:{port}"
    subprocess.run([RAY, "stop", "--force"], capture_output=True, timeout=120)


def test_a_sweep_attached_to_a_running_ray_cluster(head, tmp_path):
    t0 = time.perf_counter()
    res = train(tmp_path, "-m", "variant=A,B", "hydra/launcher=ray", f"hydra.launcher.ray.init.address={head}",
                "trainer.threads=1", "interpret.counterfactuals=2", "interpret.episodes=1", *TINY, sweep="ray")
    print(f"\n2-variant sweep through the Ray launcher (attached): {time.perf_counter() - t0:.1f} s")
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Connecting to existing Ray cluster" in res.stderr + res.stdout
    _, parents, kids = children(tmp_path)
    assert sorted(r.data.tags["ablate.variant"] for r in kids[0]) == ["A", "B"]  # children of the sweep's parent
    assert all(r.info.status == "FINISHED" for r in kids[0]) and parents[0].info.status == "FINISHED"


def test_the_plugin_alone_cannot_attach(head):
    """What the workaround is for: 1.2.2's own init passes object_store_memory to an attaching ray.init."""
    code = f"import ray; ray.init(address='{head}', object_store_memory=78643200)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert res.returncode != 0 and "object_store_memory" in res.stderr
