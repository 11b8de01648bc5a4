"""The CPU image's figures, in one run: the base image's build (scripts/base-image.sh, with --base), the image's
build cold (no layer cache) and warm (every layer cached), its size, and the smoke sweep's wall time inside the
image against the host's, back to back, each on a fresh store and data cache.

    python benchmarks/image.py [--base] [--tag localhost/ablate-bench:cpu]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE = "localhost/ablate-base:bookworm"


def timed(cmd: list[str], **env: str) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env={**os.environ, **env})
    if p.returncode != 0:
        sys.exit(f"benchmarks/image.py: {' '.join(cmd)} failed:\n{p.stderr[-3000:]}")
    return time.perf_counter() - t0


def smoke_in_image(tag: str, runs: Path) -> float:
    ctr = subprocess.run(["buildah", "from", "--pull-never", tag], capture_output=True, text=True, check=True).stdout.strip()
    try:
        return timed(["buildah", "run", "--isolation", "chroot", "-v", f"{runs}:{runs}", ctr, "--", "ablate-train",
                      "experiment=smoke", f"tracking.root={runs}", f"data.root={runs}/cache", f"hydra.sweep.dir={runs}/s"])
    finally:
        subprocess.run(["buildah", "rm", ctr], capture_output=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", action="store_true", help="also (re)build the Debian base with scripts/base-image.sh")
    ap.add_argument("--tag", default="localhost/ablate-bench:cpu")
    a = ap.parse_args()
    rows = []
    if a.base:
        rows.append(("base image (mmdebstrap, imported)", f"{timed(['bash', 'scripts/base-image.sh', BASE]):.0f} s"))
    env = {"BASE": BASE, "TORCH_INDEX": ""}
    rows.append(("image build, cold (NO_CACHE=1)", f"{timed(['bash', 'scripts/image.sh', a.tag], NO_CACHE='1', **env):.0f} s"))
    rows.append(("image build, warm (layer cache)", f"{timed(['bash', 'scripts/image.sh', a.tag], **env):.1f} s"))
    size = subprocess.run(["buildah", "images", "--format", "{{.Size}}", a.tag], capture_output=True, text=True).stdout
    rows.append(("image size", size.strip()))
    with tempfile.TemporaryDirectory() as tmp:
        inside, host = Path(tmp) / "image", Path(tmp) / "host"
        for d in (inside, host):
            d.mkdir()
            d.chmod(0o777)
        t_in = smoke_in_image(a.tag, inside)
        t_host = timed([str(ROOT / ".venv/bin/ablate-train"), "experiment=smoke", f"tracking.root={host}",
                        f"data.root={host}/cache", f"hydra.sweep.dir={host}/s"])
    rows.append(("smoke sweep inside the image / on the host", f"{t_in:.1f} s / {t_host:.1f} s ({t_in / t_host:.2f}×)"))
    subprocess.run(["buildah", "rmi", a.tag], capture_output=True)
    print("| what | figure |\n|---|---|")
    for what, fig in rows:
        print(f"| {what} | {fig} |")


if __name__ == "__main__":
    main()
