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


def test_a_bundle_run_that_the_store_does_not_hold_leaves_its_variant_to_a_seed_the_store_has(tmp_path):
    """A bundle pools the runs of several stores (rounds trained on other machines): the panels come from the runs of
    the store at hand, where another seed of the variant has them."""
    from types import SimpleNamespace

    from ablate.report.html import fetch
    from ablate.tracking import TrackingConfig, open_store

    store = open_store(TrackingConfig(root=str(tmp_path / "runs")))
    held = store.client.create_run(store.experiment_id).info.run_id
    (tmp_path / "interpret").mkdir()
    (tmp_path / "interpret" / "gallery.png").write_bytes(b"\x89PNG B")
    store.client.log_artifacts(held, str(tmp_path / "interpret"), "interpret")
    elsewhere = "0e25534813714920a0dbf49293df82f8"  # seed 0, trained into another store
    rows = [dict(run("B", rid), seed=s, source_id=rid) for s, rid in ((0, elsewhere), (1, held))]
    chosen: dict[str, str] = {}
    got = fetch(store, SimpleNamespace(runs=rows), tmp_path / "fetched", chosen=chosen)
    assert chosen == {"B": held} and (got["B"] / "gallery.png").read_bytes() == b"\x89PNG B"
