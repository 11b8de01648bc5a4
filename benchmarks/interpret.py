"""The wall time the interpretability artifacts add to the smoke sweep (goal: under 20 %).

Measured two ways: in the same sweep (each job logs `time.interpret_s`, the pass with its drawing, writing and
logging; the parent logs `time.report_html_s`), against the rest of that sweep's wall time; and as the
difference between sweeps without and with the artifacts, alternated twice on the same data cache (this
machine's speed drifts between runs, so the in-sweep share is the steadier figure).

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
        without, with_ = [], []
        for i in range(2):
            without.append(sweep(tmp, f"without{i}", "interpret.enabled=false"))
            with_.append(sweep(tmp, f"with{i}"))
        s = open_store(TrackingConfig(root=str(tmp / "with1")))
        runs = s.client.search_runs([s.experiment_id])
        inside = sum(r.data.metrics.get("time.interpret_s", 0.0) + r.data.metrics.get("time.report_html_s", 0.0)
                     for r in runs)
    base, full = min(without), min(with_)
    print(f"smoke sweep A-F without artifacts: {', '.join(f'{t:.1f}' for t in without)} s; "
          f"with: {', '.join(f'{t:.1f}' for t in with_)} s; best against best: {(full - base) / base:+.1%}")
    print(f"in the last sweep with them: {inside:.1f} s of {with_[-1]:.1f} s went to the artifacts and the page, "
          f"{inside / (with_[-1] - inside):+.1%} on top of the rest (goal < +20 %)")


if __name__ == "__main__":
    main()
