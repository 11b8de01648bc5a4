"""The report's formatting and its parts, on hand-made cells: no spread for one seed, diagnostics, per kind, the page."""

from ablate.sweep.html import markdown_html
from ablate.sweep.report import markdown
from ablate.sweep.table import METRICS, Cell, Report, by_kind, diagnostics, t95


def report():
    rows = {v: {**{k: Cell([]) for k in METRICS}, "test.ade": Cell(vals), "test.ade_ratio": Cell([x / 0.5 for x in vals])}
            for v, vals in (("A", [0.30]), ("F", [0.25, 0.27, 0.29]))}
    kinds = {"A": {"test.ade_ratio.cruise": Cell([1.5])},
             "F": {"test.ade_ratio.cruise": Cell([1.2]), "test.cause_lift.cruise": Cell([4.0]),
                   "test.cause_hit.cruise": Cell([0.5]), "test.cause_lift.nonroad": Cell([2.0]),
                   "test.cause_hit.nonroad": Cell([0.25])}}
    diags = {"A": {"test.ade_soft": Cell([0.31]), "test.top1_k1": Cell([0.9])}}
    return Report(rows, [], kinds, diags)


def test_one_seed_prints_the_value_alone_and_several_print_the_spread():
    md = markdown(report())
    assert "| A | 1 | 0.300 | 0.600 |" in md and "± 0.000" not in md
    assert "0.270 ± 0.020" in md


def test_diagnostics_and_per_kind_tables():
    assert "| A | 0.310 | 0.900 |" in diagnostics(report()).replace("soft-argmax | top-1 k=1", "")
    kinds = by_kind(report())
    assert "| A | 1.50 |" in kinds and "| F | 1.20 |" in kinds
    assert "| F | 4.00 (0.50) | 2.00 (0.25) |" in kinds  # nonroad last


def test_t95_is_students():
    assert abs(t95(2) - 4.303) < 1e-3 and abs(t95(12) - 2.179) < 1e-3  # 12 dof, not the 15-dof value


def test_the_page_renders_the_markdown_tables():
    page = markdown_html("intro **bold**\n\n| a | b |\n|---|---|\n| 1 | `x` |")
    assert "<b>bold</b>" in page and "<th>a</th>" in page and "<td><code>x</code></td>" in page and "---" not in page
