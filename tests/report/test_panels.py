"""A results document's panel overlays outlive the store: fetched once, kept beside the bundle with the run they came
from, shown from there while that run is one of the bundle's, left out once it is not."""

import json

from ablate.report.bundle import Bundle
from ablate.report.docs import _keep_panels, _kept_panels


def run(label: str, run_id: str, status: str = "FINISHED") -> dict:
    return {"label": label, "variant": label, "run_id": run_id, "status": status, "config_key": f"k{label}",
            "config_hash": f"h{run_id}", "seed": 0}


def test_a_kept_panel_shows_while_its_run_is_in_the_bundle_and_not_after(tmp_path):
    fetched = tmp_path / "fetched"
    fetched.mkdir()
    for v in ("B", "F"):
        (fetched / f"{v}.png").write_bytes(b"\x89PNG " + v.encode())
    folder = tmp_path / "bundle"
    folder.mkdir()
    _keep_panels(folder, {v: fetched / f"{v}.png" for v in ("B", "F")}, {"B": "r1", "F": "r2"})
    assert json.loads((folder / "panels" / "panels.json").read_text())["B"] == {"run_id": "r1", "file": "B.png"}
    kept = _kept_panels(folder, Bundle(runs=[run("B", "r1"), run("F", "r2")]))
    assert sorted(kept) == ["B", "F"] and kept["F"].read_bytes() == b"\x89PNG F"
    # F's run replaced by another, B's no longer finished: neither panel is the bundle's any more
    assert _kept_panels(folder, Bundle(runs=[run("B", "r1", "RUNNING"), run("F", "r9")])) == {}
    assert not list((folder / "panels").glob(".*tmp"))  # every file written whole


def test_no_kept_panels_is_no_panel():
    from pathlib import Path

    assert _kept_panels(Path("/nonexistent"), Bundle()) == {}
