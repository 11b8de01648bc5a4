"""The README's main job, the A-F smoke sweep, end to end: six finished runs, every attention variant's
interpretability artifacts in its run, and the sweep's HTML page opened in a real headless Chromium."""

import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ablate.config import VARIANTS
from helpers.browser import Browser
from helpers.train import children, train

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("smoke")
    return tmp, train(tmp, "experiment=smoke", sweep="smoke")


def test_the_smoke_sweep_trains_all_six_variants(smoke):
    tmp, res = smoke
    assert res.returncode == 0, res.stderr[-3000:]
    _, parents, kids = children(tmp)
    assert sorted(r.data.tags["ablate.variant"] for r in kids[0]) == list(VARIANTS)
    assert all(r.info.status == "FINISHED" for r in kids[0])
    for v in VARIANTS:
        assert f"| {v} | 1 |" in res.stdout
    assert "attention on the cause per scenario kind" in res.stdout
    from ablate.report.samples import read_samples
    from ablate.world import KINDS

    s, _, _ = children(tmp)
    for r in kids[0]:  # the closed loop's per-scene values, with each driven scene's kind, for the claims
        x = read_samples(s, r.info.run_id)
        assert x is not None and len(x["closed_loop_score"]) == len(x["closed_loop_kind"]) == 8, r.data.tags["ablate.variant"]
        assert set(x["closed_loop_kind"]) <= set(range(len(KINDS))) and len(x["ade"]) > 8
        if r.data.tags["ablate.variant"] != "A":  # a few maps kept, for their stability across seeds
            assert x["attention_map"].dtype == np.float16 and len(x["attention_map"]) == min(64, len(x["ade"]))
            assert len(x.get("faith_gain_m", [])) == len(x.get("faith_scene", [])) == len(x.get("faith_kind", []))
        m = r.data.metrics  # the validation scenes driven too (what a recipe is chosen on), and the IDM reference
        assert "ablate.val_closed_loop_error" not in r.data.tags and m["val.closed_loop.scenes"] == 4
        assert 0 <= m["val.closed_loop.score"] <= 1 and "closed_loop_ref.idm.score" in m
        assert m["recovery.round_s"] > 0 and "recovery.samples" in m  # the ablation's recovery data, one small round


def _open(data: bytes, name: str) -> Image.Image:
    img = Image.open(io.BytesIO(data))
    img.load()
    assert img.width > 16 and img.height > 16, name
    return img


def test_every_attention_run_logged_its_artifacts_and_they_open(smoke):
    tmp, _ = smoke
    s, _, kids = children(tmp)
    for r in kids[0]:
        v, rid = r.data.tags["ablate.variant"], r.info.run_id
        top = {a.path for a in s.client.list_artifacts(rid)}
        if v == "A":
            assert "interpret" not in top and "test.cf_jsd" not in r.data.metrics
            continue
        assert "ablate.interpret_error" not in r.data.tags, r.data.tags.get("ablate.interpret_error")
        local = Path(s.client.download_artifacts(rid, "interpret", str(tmp / "dl" / v)))
        for name in ("gallery.png", "histogram.png", "counterfactual.png", "failures.png"):
            _open((local / name).read_bytes(), f"{v}/{name}")
        panel = json.loads((local / "panel.json").read_text())
        for row in panel:
            _open((local / row["file"]).read_bytes(), row["file"])
        for ep in json.loads((local / "episodes.json").read_text()):
            assert _open((local / ep["gif"]).read_bytes(), ep["gif"]).n_frames == ep["frames"]
        for key in ("test.cf_jsd", "test.cf_mass_left", "test.cf_traj_change_m", "test.cause_lift", "time.interpret_s"):
            assert key in r.data.metrics, (v, key)
        assert any(k.startswith("test.cause_lift.") for k in r.data.metrics)
        assert ("gallery_objects.png" in {p.name for p in local.iterdir()}) == (v in ("D", "E", "F"))


@pytest.mark.services
def test_the_sweep_page_loads_in_a_real_browser(smoke):
    tmp, _ = smoke
    s, parents, _ = children(tmp)
    pid = parents[0].info.run_id
    assert "report/index.html" in {a.path for a in s.client.list_artifacts(pid, "report")}
    page = tmp / "runs" / "reports" / pid / "index.html"
    html = page.read_text()
    for v in VARIANTS[1:]:
        assert f"<th>{v}</th>" in html
    assert "<title>ablate: smoke " in html  # the page names the sweep's experiment
    with Browser(width=1400) as b:
        res = b.open(page.as_uri(), ids=("claims",))
    assert res.errors == [], res.errors
    assert res.images >= 5 * 8 and res.broken == [], res.broken  # at least every variant's panel
    assert res.scroll_width <= 1400, f"the page scrolls sideways at 1,400 px: {res.scroll_width} px wide"
    assert res.tops["claims"] < res.height / 3, f"the claims start at {res.tops['claims']:.0f} of {res.height} px"
    shot = np.asarray(_open(res.screenshot, "screenshot").convert("L"), np.float32)
    assert shot.std() > 10 and (shot < 200).mean() > 0.05, "the screenshot is blank"


@pytest.mark.services
def test_the_browser_check_measures_a_page_that_scrolls_sideways(tmp_path):
    wide = tmp_path / "wide.html"
    wide.write_text("<!doctype html><html><head><link rel='icon' href='data:,'></head><body><p>top</p>"
                    "<div style='width:3000px;height:5000px'></div><h2 id='late'>late</h2></body></html>")
    with Browser(width=1400) as b:
        res = b.open(wide.as_uri(), ids=("late", "absent"))
    assert res.scroll_width > 1400 and res.tops["late"] > 5000 and "absent" not in res.tops


@pytest.mark.services
def test_the_browser_check_catches_a_broken_page(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text("<!doctype html><html><head><link rel='icon' href='data:,'></head><body><p>x</p>"
                   "<img alt='missing' src='missing.png'><script>console.error('boom')</script></body></html>")
    with Browser() as b:
        res = b.open(bad.as_uri())
    assert res.broken == ["missing"]
    assert any("boom" in e for e in res.errors) and any("missing.png" in e or "FILE_NOT_FOUND" in e for e in res.errors)
