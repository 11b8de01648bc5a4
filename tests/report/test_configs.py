"""Rows, runs and claims keyed by configuration, on a real component sweep: `variant=B model/attention=atrous,local`
over two seeds gives two rows of n = 2, four distinct run names, two page columns; `ablate-report --parent` refuses
a training run's id and writes nothing."""

import hashlib
import subprocess
import sys

import pytest

from ablate.report.table import collect
from helpers.train import TINY, children, train

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def components(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("components")
    res = train(tmp, "-m", "variant=B", "model/attention=atrous,local", "seed=0,1", *TINY)
    return tmp, res


def test_a_component_sweep_gives_one_row_per_configuration(components):
    tmp, res = components
    assert res.returncode == 0, res.stderr[-3000:]
    s, parents, kids = children(tmp)
    names = sorted(r.info.run_name for r in kids[0])
    assert names == ["B·atrous-seed0", "B·atrous-seed1", "B·local-seed0", "B·local-seed1"]
    labels = {r.data.tags["ablate.label"] for r in kids[0]}
    assert labels == {"B · attention=atrous", "B · attention=local"}
    keys = {lab: {r.data.tags["ablate.config_key"] for r in kids[0] if r.data.tags["ablate.label"] == lab} for lab in labels}
    assert all(len(k) == 1 for k in keys.values()) and len(set.union(*keys.values())) == 2  # one key per row, two rows
    rep = collect(s, parents[0].info.run_id)
    assert sorted(rep.rows) == sorted(labels)
    assert all(rep.rows[lab]["test.ade"].n == 2 for lab in labels)
    assert "| B · attention=atrous | 2 |" in res.stdout and "| B · attention=local | 2 |" in res.stdout
    assert "Δ against B · attention=atrous, the first row: the table has no A" in res.stdout
    # the parent carries each configuration's headline metrics for the MLflow UI
    m = s.client.get_run(parents[0].info.run_id).data.metrics
    assert {"B-attention-atrous/test.ade", "B-attention-local/test.ade"} <= set(m)
    assert m["B-attention-atrous/test.ade"] == pytest.approx(rep.rows["B · attention=atrous"]["test.ade"].mean)


def test_the_page_has_a_column_per_configuration(components):
    tmp, _ = components
    s, parents, _ = children(tmp)
    page = (tmp / "runs" / "reports" / parents[0].info.run_id / "index.html").read_text()
    assert page.count("<tr><th>B · attention=atrous</th>") >= 2 and page.count("<tr><th>B · attention=local</th>") >= 2
    assert "<title>ablate: sweep " in page


def _artifacts(s, run_id, tmp):
    local = s.client.download_artifacts(run_id, "", str(tmp))
    from pathlib import Path

    return {str(p.relative_to(local)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(local).rglob("*")) if p.is_file()}


def test_report_refuses_a_training_run_as_parent_and_writes_nothing(components, tmp_path):
    tmp, _ = components
    s, _, kids = children(tmp)
    child = kids[0][0].info.run_id
    before = _artifacts(s, child, tmp_path / "before")
    reports = sorted(p.name for p in (tmp / "runs" / "reports").iterdir())
    r = subprocess.run([sys.executable, "-m", "ablate.report.cli", "--parent", child, "--root", str(tmp / "runs")],
                       capture_output=True, text=True, cwd=tmp, timeout=600)
    assert r.returncode == 2 and r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and f"run {child} is not a sweep's parent run" in r.stderr
    assert _artifacts(s, child, tmp_path / "after") == before  # byte for byte
    assert sorted(p.name for p in (tmp / "runs" / "reports").iterdir()) == reports
