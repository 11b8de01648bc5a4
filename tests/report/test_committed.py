"""The committed results documents are what their committed bundles compute, to the last digit:
`ablate-report --bundle docs/results/study3 --results docs/results.md` (the study at the adopted recipe),
`ablate-report --bundle docs/results/study2 --results docs/study2.md` (the study before it),
`ablate-report --bundle docs/results/attention --results docs/attention.md` (attention that explains, at a later
commit) and `ablate-report --bundle docs/results/study --results docs/study1.md` (the first study) reproduce their
claims and their tables; `ablate-report --recipe docs/recipe.md --bundle docs/results/recipe` (the recipe's own
ablation) and `ablate-report --recipe docs/recovery.md --bundle docs/results/recovery` (its recovery rounds, at one
commit) their whole documents."""

from pathlib import Path

import pytest

from ablate.report.bundle import load
from ablate.report.docs import write_results_bundle

ROOT = Path(__file__).resolve().parents[2]


def table_rows(text: str) -> list[str]:
    """The claims' rows and every table row of a configuration (the figures a reader would quote)."""
    return [ln for ln in text.splitlines() if ln.startswith(("| primary |", "| secondary |", "| A |", "| B |", "| C |",
                                                             "| D |", "| E |", "| F |"))]


@pytest.mark.parametrize(("doc", "bundle"), [pytest.param("results.md", "study3", marks=pytest.mark.slow),
                                            pytest.param("study2.md", "study2", marks=pytest.mark.slow),
                                            pytest.param("attention.md", "attention", marks=pytest.mark.slow),
                                            pytest.param("study1.md", "study", marks=pytest.mark.slow)])
def test_the_committed_results_are_what_their_bundle_computes(tmp_path, doc, bundle):
    folder = ROOT / "docs" / "results" / bundle
    committed = table_rows((ROOT / "docs" / doc).read_text())
    assert any(ln.startswith("| primary |") for ln in committed), f"docs/{doc} has no claims table"
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "attention").symlink_to(ROOT / "docs" / "results" / "attention")  # its section's bundle
    assert write_results_bundle(load(folder), folder, tmp_path / doc, None) == 0
    written = (tmp_path / doc).read_text()
    assert table_rows(written) == committed
    # the panel overlays too, the store long gone: the bundle keeps them (ablate.report.docs._keep_panels)
    panels = [ln.split("](")[0] for ln in written.splitlines() if ln.startswith("![panel of")]
    assert panels == [ln.split("](")[0] for ln in (ROOT / "docs" / doc).read_text().splitlines() if ln.startswith("![panel of")]
    for ln in written.splitlines():
        if ln.startswith("![panel of"):
            assert (tmp_path / ln.split("](")[1].rstrip(")")).is_file(), ln


@pytest.mark.parametrize(("doc", "bundle"), [("recipe.md", "recipe"), ("recovery.md", "recovery")])
def test_the_committed_recipe_tables_are_what_their_bundles_compute(tmp_path, doc, bundle):
    from ablate.report.cli import main

    assert main(["--recipe", str(tmp_path / doc), "--bundle", str(ROOT / "docs" / "results" / bundle)]) == 0
    written = (tmp_path / doc).read_text().replace(str(tmp_path / doc), f"docs/{doc}")
    assert written.replace(str(ROOT / "docs" / "results" / bundle), f"docs/results/{bundle}") == \
        (ROOT / "docs" / doc).read_text()
