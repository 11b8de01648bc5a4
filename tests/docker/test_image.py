"""docker/ for real: the CPU image built with buildah (scripts/image.sh, on a base that scripts/base-image.sh makes
from Debian's packages when it is missing), the smoke sweep run inside it on a mounted store that the host then
reads, two builds of one commit installing the same packages, and the CUDA Dockerfile built up to its CUDA layer.
The build scripts' bad input is checked without building."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

from helpers import images
from helpers.train import children

pytestmark = [pytest.mark.slow, pytest.mark.services]

ROOT = images.ROOT
IN_IMAGE = "/home/ablate/ablate"


def sh(*cmd: str, env: dict | None = None, timeout: int = 1200) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout,
                          env={**os.environ, **(env or {})})


def ok(p: subprocess.CompletedProcess) -> str:
    assert p.returncode == 0, (p.stdout[-3000:], p.stderr[-3000:])
    return p.stdout


def built(name: str) -> str:
    """The image of a background build (helpers.images), once it has succeeded."""
    if shutil.which("buildah") is None:
        pytest.fail("buildah is missing: `make services` (scripts/system-deps.sh) installs it")
    for step in ("base", name):
        p, seconds = images.result(step)
        ok(p)
        print(f"image build {step}: {seconds:.1f} s")
    return {"cpu": images.TAG, "again": images.AGAIN, "cuda_deps": images.CUDA_DEPS}[name]


def in_image(tag: str, *cmd: str, volumes: tuple[str, ...] = (), timeout: int = 900) -> str:
    """Run a command in a fresh container of `tag` (as the image's user), then remove the container."""
    ctr = ok(sh("buildah", "from", "--pull-never", tag)).strip()
    try:
        vols = [a for v in volumes for a in ("-v", v)]
        return ok(sh("buildah", "run", "--isolation", "chroot", *vols, ctr, "--", *cmd, timeout=timeout))
    finally:
        sh("buildah", "rm", ctr)


@pytest.fixture(scope="module")
def image():
    return built("cpu")


def test_the_image_runs_the_smoke_sweep_as_its_user_into_a_mounted_store(image, tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    runs.chmod(0o777)  # the image's user (uid 1000) writes there
    assert in_image(image, "id", "-u").strip() != "0"
    config = ok(sh("buildah", "inspect", "--type", "image", "--format", "{{.OCIv1.Config.Cmd}} {{.OCIv1.Config.Volumes}}",
                   image))
    assert config.startswith("[make smoke]") and f"{IN_IMAGE}/runs" in config, config  # the default: the smoke sweep
    assert in_image(image, "sh", "-c", "ls conf/variant && test -d .venv").split() == [f"{v}.yaml" for v in "ABCDEF"]
    # the same absolute path inside and out, so that the store's artifact locations hold on the host too
    in_image(image, "ablate-train", "experiment=smoke", f"tracking.root={runs}", f"data.root={runs}/cache",
             f"hydra.sweep.dir={runs}/sweeps", volumes=(f"{runs}:{runs}",))
    _, parents, kids = children(tmp_path)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert sorted(r.data.tags["ablate.variant"] for r in kids[0] if r.info.status == "FINISHED") == list("ABCDEF")
    report = sh(str(ROOT / ".venv/bin/ablate-report"), "--root", str(runs))
    assert report.returncode == 0 and all(f"| {v} " in ok(report) for v in "ABCDEF"), report.stdout[-2000:]


def test_two_builds_of_one_commit_install_the_same_packages(image):
    """The second build reuses nothing (NO_CACHE=1): its packages come from docker/constraints.txt again."""
    again = built("again")
    try:
        freeze = [in_image(t, ".venv/bin/pip", "freeze", "--all", "--exclude-editable") for t in (image, again)]
    finally:
        sh("buildah", "rmi", again)
    assert freeze[0] == freeze[1] and "torch==2.13.0+cpu" in freeze[0]
    pinned = {ln for ln in (ROOT / "docker/constraints.txt").read_text().splitlines() if ln and not ln.startswith("#")}
    installed = {ln for ln in freeze[0].splitlines() if not ln.startswith("pip==")}  # the installer, the base's own
    assert {_name(ln) for ln in installed} == {_name(ln) for ln in pinned}


def _name(pin: str) -> str:
    """`Typing_Extensions==4.1` and `typing-extensions==4.1` are one pin (PEP 503 names)."""
    name, _, version = pin.partition("==")
    return f"{name.lower().replace('_', '-').replace('.', '-')}=={version}"


def test_the_cuda_dockerfile_builds_up_to_its_cuda_layer():
    tag = built("cuda_deps")
    try:
        out = in_image(tag, ".venv/bin/python", "-c",
                       "import importlib.util as u, mlflow, hydra; print(u.find_spec('torch') is None)")
    finally:
        sh("buildah", "rmi", tag)
    assert out.strip().splitlines()[-1] == "True"  # everything but torch: the CUDA layer is the next stage


def test_a_missing_build_engine_or_base_is_one_line(tmp_path):
    bare = tmp_path / "bin"
    bare.mkdir()
    for tool in ("bash", "sed", "head", "dirname", "cat", "tr", "sort", "grep", "xargs", "python3"):
        if (found := shutil.which(tool)) is not None:
            (bare / tool).symlink_to(found)
    p = subprocess.run(["bash", "scripts/image.sh"], capture_output=True, text=True, cwd=ROOT, timeout=60,
                       env={"PATH": str(bare), "HOME": str(tmp_path)})
    assert p.returncode == 1 and p.stderr.count("\n") == 1, p.stderr
    assert "neither docker" in p.stderr and "buildah" in p.stderr and "install" in p.stderr
    p = sh("bash", "scripts/image.sh", "localhost/ablate-test:never", env={"BASE": "localhost/no-such-base:1"},
           timeout=120)
    assert p.returncode == 1 and p.stderr.count("\n") == 1, p.stderr
    assert "base image localhost/no-such-base:1 is neither local nor pullable" in p.stderr
