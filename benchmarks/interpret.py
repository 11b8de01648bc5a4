"""The wall time the interpretability artifacts add to the smoke sweep (goal: under 20 %): the A-F smoke sweep
twice in this process's machine, without and with them, on the same (already built) data cache.

    python benchmarks/interpret.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path


def sweep(tmp: Path, name: str, *extra: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ablate.train", "experiment=smoke", f"tracking.root={tmp}/{name}",
                    f"hydra.sweep.dir={tmp}/{name}/sweep", *extra], check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    from ablate.tracking import TrackingConfig, open_store

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        sweep(tmp, "warm", "interpret.enabled=false", "variant=A")  # the data cache and imports, once
        base = sweep(tmp, "without", "interpret.enabled=false")
        full = sweep(tmp, "with")
        s = open_store(TrackingConfig(root=str(tmp / "with")))
        inside = sum(r.data.metrics.get("time.interpret_s", 0.0) for r in s.client.search_runs([s.experiment_id]))
    print(f"smoke sweep A-F without artifacts: {base:.1f} s; with: {full:.1f} s; "
          f"extra {full - base:+.1f} s = {(full - base) / base:+.1%} (goal < +20 %)")
    print(f"time inside the interpretability pass (sum of time.interpret_s over 5 runs): {inside:.1f} s "
          f"= {inside / base:.1%} of the sweep without it; the rest is the HTML page and artifact logging")


if __name__ == "__main__":
    main()
