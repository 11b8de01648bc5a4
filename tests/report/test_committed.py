"""The committed study: docs/results.md's claims table is what its committed bundle computes, to the last digit
(`ablate-report --bundle docs/results/study --results docs/results.md` reproduces it)."""

from pathlib import Path

from ablate.report.bundle import load
from ablate.report.docs import write_results_bundle

ROOT = Path(__file__).resolve().parents[2]


def claims_rows(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith(("| primary |", "| secondary |"))]


def test_the_committed_results_are_what_their_bundle_computes(tmp_path):
    folder = ROOT / "docs" / "results" / "study"
    committed = claims_rows((ROOT / "docs" / "results.md").read_text())
    assert committed, "docs/results.md has no claims table"
    assert write_results_bundle(load(folder), folder, tmp_path / "results.md", None) == 0
    assert claims_rows((tmp_path / "results.md").read_text()) == committed
