"""The report's formatting and its parts, on hand-made cells: no spread for one seed, diagnostics, per kind, the page,
the CSV (intervals, Δ against A, best), ties and LaTeX."""

import math
from pathlib import Path

import pytest

from ablate.report.html import markdown_html
from ablate.report.render import markdown, to_csv, to_latex
from ablate.report.table import (
    CLOSED_LOOP,
    METRICS,
    Cell,
    Report,
    best,
    by_kind,
    closed_loop,
    collect,
    diagnostics,
    explains,
    t95,
)


def report():
    rows = {v: {**{k: Cell([]) for k in METRICS}, "test.ade": Cell(vals), "test.ade_ratio": Cell([x / 0.5 for x in vals])}
            for v, vals in (("A", [0.30]), ("F", [0.25, 0.27, 0.29]))}
    kinds = {"A": {"test.ade_ratio.cruise": Cell([1.5])},
             "F": {"test.ade_ratio.cruise": Cell([1.2]), "test.cause_lift.cruise": Cell([4.0]),
                   "test.cause_hit.cruise": Cell([0.5]), "test.cause_lift.nonroad": Cell([2.0]),
                   "test.cause_hit.nonroad": Cell([0.25]), "test.road_ahead_cause_lift.cruise": Cell([5.0]),
                   "test.road_ahead_cause_hit.cruise": Cell([0.75]), "test.cause_lift_over_baseline.cruise": Cell([0.8]),
                   "test.cause_lift_over_baseline.nonroad": Cell([1.5])}}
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
    assert "| *road ahead (a trivial map)* | 5.00 (0.75) | – |" in kinds  # on cruise scenes it beats F's attention
    assert kinds.split("lift over the better trivial map")[1].count("| F | 0.80 | 1.50 |") == 1


def test_attention_that_explains_is_a_table_of_the_rows_with_a_map():
    """The four measures of issue 'attention that explains', per configuration that has them (A has no map)."""
    rep = report()
    rep.rows["F"] |= {"test.faithfulness_m": Cell([0.12, 0.10]), "test.sanity_rho": Cell([0.2, 0.3]),
                      "test.sanity_pass": Cell([1.0, 1.0]), "test.cause_lift_over_baseline": Cell([1.5, 2.5])}
    text = explains(rep)
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and not ln.startswith("| configuration")]
    assert rows == ["| F | 3 | 0.110 ± 0.014 | 0.250 ± 0.071 | 1.000 ± 0.000 | 2.000 ± 0.707 |"]
    assert "faithfulness (m)" in text and explains(report()) == ""
    assert text in markdown(rep) and text not in markdown(report())


def test_t95_is_students():
    assert abs(t95(2) - 4.303) < 1e-3 and abs(t95(12) - 2.179) < 1e-3  # 12 dof, not the 15-dof value


def test_the_page_renders_the_markdown_tables():
    page = markdown_html("intro **bold**\n\n| a | b |\n|---|---|\n| 1 | `x` |")
    assert "<b>bold</b>" in page and "<th>a</th>" in page and "<td><code>x</code></td>" in page and "---" not in page


def three():
    """A, B, C on ADE: A two seeds, B ties A's mean, C three seeds and the best; collision: all tie."""
    def row(ade, col):
        return {**{k: Cell([]) for k in METRICS}, "test.ade": Cell(ade), "test.collision_rate": Cell(col)}
    return Report({"A": row([0.30, 0.34], [0.1]), "B": row([0.32, 0.32], [0.1]), "C": row([0.20, 0.22, 0.24], [0.1])}, [])


def test_csv_has_every_cell_with_its_interval_delta_and_best():
    import csv
    import io

    rows = {(r["config"], r["metric"]): r for r in csv.DictReader(io.StringIO(to_csv(three())))}
    assert set(rows) == {(v, k) for v in "ABC" for k in ("test.ade", "test.collision_rate")}  # empty columns left out
    a, c = rows["A", "test.ade"], rows["C", "test.ade"]
    assert a["n"] == "2" and float(a["mean"]) == pytest.approx(0.32) and float(a["std"]) == pytest.approx(0.02 * 2**0.5)
    # the 95 % interval's half-width: t(0.975, n - 1) s / sqrt(n), here t(2) = 4.303 for three seeds
    assert float(c["ci95"]) == pytest.approx(4.3027 * 0.02 / 3**0.5, rel=1e-4)
    assert float(c["delta"]) == pytest.approx(-0.10) and c["delta_against"] == "A"
    assert float(a["delta"]) == 0.0 and float(rows["B", "test.ade"]["delta"]) == pytest.approx(0.0)
    assert (c["best"], a["best"], rows["B", "test.ade"]["best"]) == ("1", "0", "0")
    assert {rows[v, "test.collision_rate"]["best"] for v in "ABC"} == {"0"}  # a column where all tie marks none
    assert math.isnan(float(rows["A", "test.collision_rate"]["ci95"]))  # one seed: no interval


def test_ties_share_the_best_and_delta_is_against_a():
    rep = three()
    rep.rows["B"]["test.ade"] = Cell([0.20, 0.22, 0.24])  # B now ties C for the best
    assert best(rep, "test.ade") == {"B", "C"}
    md = markdown(rep, "ade,collision_rate")
    assert "| A | 2 | 0.320 ± 0.028 | 0.100 |" in md  # A has no Δ against itself
    assert "**0.220 ± 0.020 (Δ -0.100)**" in md and "0.100 (Δ +0.000)" in md


def test_without_a_the_delta_is_against_the_first_row_and_the_caption_says_so():
    rep = three()
    del rep.rows["A"]
    md = markdown(rep, "ade")
    assert "| B | 2 | 0.320 ± 0.000 |" in md and "(Δ -0.100)" in md and "Δ against B, the first row: the table has no A" in md


def test_the_columns_are_the_compact_set_unless_chosen():
    from ablate.report.table import COMPACT, pick

    rep = three()
    assert pick(rep) == ["test.ade"]  # the compact set, less the columns no row has
    assert pick(rep, "all") == ["test.ade", "test.collision_rate"] and pick(rep, "collision_rate,ade") == [
        "test.collision_rate", "test.ade"]
    assert "test.collision_rate" not in COMPACT and "collision rate" not in markdown(rep).split("\n")[0]
    with pytest.raises(ValueError, match="no column 'adee'; known: ade, "):
        pick(rep, "adee")


def test_fig6_is_the_papers_four_panels_one_colour_per_row_95_intervals_and_na():
    from ablate.report.render import figure
    from ablate.report.table import FIG6

    rows = {v: {**{k: Cell([]) for k in METRICS}, "test.ade": Cell(ade), "test.fde": Cell([2 * x for x in ade]),
                "test.collision_m2": Cell([0.001] * len(ade)), "test.entropy_norm": Cell(ent)}
            for v, ade, ent in (("A", [0.30, 0.32], []), ("F", [0.25, 0.27, 0.29], [0.4, 0.5, 0.6]))}
    rep = Report(rows, [])
    fig = figure(rep, list(FIG6), ncols=4, width=2.6, height=2.4)
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == ["ADE (m)", "FDE (m)", "collision (m²)", "S/log l"]
    bars = [b for b in axes[0].patches]
    assert len({b.get_facecolor() for b in bars}) == 2  # one colour per row
    segs = axes[0].collections[0].get_segments()  # the error bars: the 95 % interval over seeds
    assert [abs(s[1][1] - s[0][1]) / 2 for s in segs] == pytest.approx([rows[v]["test.ade"].ci95 for v in ("A", "F")])
    assert [t.get_text() for t in axes[3].texts] == ["n/a"]  # A has no attention: no bar that reads as 0
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_latex_is_booktabs_escapes_and_bolds_the_best():
    tex = to_latex(three(), "ade,collision_rate")
    assert tex.startswith(r"\begin{tabular}{lcc}") and r"\toprule" in tex and tex.rstrip().endswith(r"\end{tabular}")
    assert r"Model & ADE (m) & collision rate \\" in tex and r"\midrule" in tex and r"\bottomrule" in tex
    assert r"C & \textbf{0.220 $\pm$ 0.020} & 0.100 \\" in tex and r"A & 0.320 $\pm$ 0.028 & 0.100 \\" in tex
    assert "±" not in tex and "%" not in tex.replace(r"\%", "")


def test_the_sweep_command_is_rerunnable_from_another_clone():
    from types import SimpleNamespace

    from ablate.report.docs import _command

    root = Path(__file__).resolve().parents[2]
    tags = {"ablate.overrides": f"experiment=ablation tracking.root={root}/runs/abl data.root=/mnt/other/cache "
                                "hydra.sweep.dir=/mnt/other/sweeps model.feature_net.width=32 interpret.out=/mnt/x"}
    cmd = _command(SimpleNamespace(tags=tags))
    # inside the checkout: relative; a location elsewhere: left out; any other absolute value: kept as it is
    assert cmd == "ablate-train experiment=ablation tracking.root=runs/abl model.feature_net.width=32 interpret.out=/mnt/x"


def test_the_closed_loop_table_puts_the_references_first_and_reads_the_runs_own_keys(tmp_path):
    """Collected from a real store: a run's closed_loop.<metric> are its own, closed_loop_ref.<policy>.<metric> its
    references'; per-kind keys (closed_loop.<metric>.<kind>) go to the per-kind table only, not the main one."""
    from ablate.tracking import TrackingConfig, end_run, job_run, open_store, start_parent

    store = open_store(TrackingConfig(root=str(tmp_path)))
    parent = start_parent(store, "sweep", {})
    for seed, score in ((0, 0.5), (1, 0.7)):
        with job_run(store, f"F-seed{seed}", {"ablate.variant": "F", "ablate.seed": str(seed)}, parent) as run:
            run.log_metrics({"closed_loop.score": score, "closed_loop.score.cruise": 0.9, "closed_loop_ref.expert.score": 0.96,
                             "closed_loop.collision_at_fault.cruise": 0.5 * seed, "closed_loop.stuck.cruise": 0.0,
                             "closed_loop.collision_at_fault.cause.vehicle": 1.0,
                             "closed_loop_ref.cv.score": 0.3 + seed / 10, "closed_loop_ref.idm.score": 0.8, "test.ade": 1.0,
                             "closed_loop.suite.nudge.pass": 0.25 * seed, "closed_loop.suite.nudge.scenes": 20,
                             "closed_loop.suite.nudge.fail.stuck": 0.5 - 0.25 * seed,
                             "closed_loop.suite.nudge.fail.collision_at_fault": 0.5, "closed_loop.suite.nudge.fail.offroad": 0.0,
                             "closed_loop_ref.idm.suite.nudge.pass": 0.4, "closed_loop_ref.expert.suite.nudge.pass": 1.0}, 3)
    end_run(store, parent)
    rep = collect(store, parent)
    assert set(rep.closed) == {"F", "expert", "cv", "idm"}
    assert set(rep.closed["F"]) == {"score", "suite.nudge.pass", "suite.nudge.fail.stuck",
                                    "suite.nudge.fail.collision_at_fault", "suite.nudge.fail.offroad",
                                    "score.cruise", "collision_at_fault.cruise", "stuck.cruise"}
    table, suites = closed_loop(rep).split("stress suites")
    table, per_kind = table.split("closed loop per scenario kind")
    assert [ln for ln in per_kind.splitlines() if ln.startswith("| ")] == [
        "| policy | cruise |", "| F | 0.90 (0.25 / 0.00) |"]  # the kinds that were driven; the references log none
    suites, why = suites.split("why the drives failed")
    assert [ln for ln in why.splitlines() if ln.startswith("| ") and "policy" not in ln] == [
        "| F | collision_at_fault 0.50, stuck 0.38 |"]  # the means over seeds, the commonest first, none at 0
    lines = [ln for ln in table.splitlines() if ln.startswith("| ") and "policy" not in ln]
    assert [ln.split("|")[1].strip() for ln in lines] == ["expert (reference)", "constant velocity (reference)",
                                                          "IDM (reference)", "F"]
    score = list(CLOSED_LOOP).index("score") + 2
    assert [ln.split("|")[score].strip() for ln in lines] == ["0.960", "0.350", "0.800", "0.600"]
    rows = [ln.split("|")[1:3] for ln in suites.splitlines() if ln.startswith("| ") and "policy" not in ln]
    assert [(a.strip(), b.strip()) for a, b in rows] == [("expert (reference)", "1.000"), ("IDM (reference)", "0.400"),
                                                          ("F", "0.125")]  # cv drove no suite: no row
    assert "closed loop" in markdown(rep) and rep.rows["F"]["closed_loop.score"].mean == 0.6


def test_the_page_lists_each_variant_s_worst_drives_first(tmp_path):
    from ablate.drive.rules import METRICS
    from ablate.report.html import worst_drives

    f = tmp_path / "F"
    f.mkdir()
    head = "policy,seed,kind,causes,ended,broke," + ",".join(METRICS)
    row = lambda policy, seed, score, collision: (f"{policy},{seed},cruise,road,{'collision' if collision else ''},"
                                                  + ("collision+collision_at_fault," if collision else ",")
                                                  + ",".join(str(collision if m.startswith("collision") else score if m == "score" else 0)
                                                             for m in METRICS))
    (f / "scenes.csv").write_text("\n".join([head, row("expert", 1, 1.0, 0), row("F", 1, 0.9, 0), row("F", 2, 0.1, 1),
                                             row("F", 3, 0.5, 0)]) + "\n")
    lines = [ln for ln in worst_drives({"F": f}, n=2).splitlines()[2:]]
    assert [ln.split("|")[2].strip() for ln in lines] == ["2", "3"]  # the expert's row is not the model's
    assert "collision, collision_at_fault" in lines[0] and "| none |" in lines[1]


def study_rows(text: str) -> tuple[dict[str, str], dict[tuple[str, str], dict[str, str]]]:
    """A one-change table (docs/recipe.md, docs/shapes.md) read back: what each row changes, and each (row,
    variant)'s cells by column name."""
    lines = [[c.strip() for c in ln.strip().strip("|").split(" | ")] for ln in text.splitlines() if ln.startswith("| ")]
    what = {r[0].strip("`"): r[1] for r in lines if len(r) == 2 and r[0] != lines[0][0]}
    head = next(r for r in lines if len(r) > 2)
    return what, {(r[0].strip("`"), r[1]): dict(zip(head, r)) for r in lines if len(r) > 2 and r is not head}


def test_the_shapes_table_groups_by_shape_shows_the_seeds_range_and_the_steps_each_bought(tmp_path):
    """`ablate-report --shapes` from a real store: one row per conf/shape/ file, the default first, the Δ against
    it, the headline's range over seeds, and the training steps each shape reached in the same time."""
    from ablate.report.cli import main
    from ablate.tracking import TrackingConfig, end_run, job_run, open_store, start_parent

    store = open_store(TrackingConfig(root=str(tmp_path)))
    parent = start_parent(store, "shapes", {})
    for shape, ratios, steps in (("default", (0.6, 0.5), 600), ("stride_4", (0.7, 0.9), 300)):
        for seed, ratio in enumerate(ratios):
            tags = {"ablate.variant": "A", "ablate.seed": str(seed), "ablate.choice.shape": shape}
            with job_run(store, f"A-seed{seed}", tags, parent) as run:
                run.log_metrics({"val.ade_ratio": ratio, "train.steps": steps, "train.samples_per_s": 30.0,
                                 "val.closed_loop.score": 1 - ratio, "val.closed_loop.stuck": 0.1 * seed}, steps)
    end_run(store, parent)
    out = tmp_path / "shapes.md"
    assert main(["--root", str(tmp_path), "--shapes", str(out), "--parent", parent]) == 0
    text = out.read_text()
    assert text.startswith("# Model and batch shapes at equal wall time") and f"--shapes {out} --parent {parent}" in text
    what, rows = study_rows(text)
    assert list(what) == ["default", "stride_4"] and list(rows) == [("default", "A"), ("stride_4", "A")]
    base, other = rows["default", "A"], rows["stride_4", "A"]
    assert base["ADE / CV"] == "0.550 (0.500–0.600, n=2)" and base["steps"] == "600"
    # paired by seed: +0.1 and +0.4, their mean and 95 % t-interval (t at 1 degree of freedom, 12.706 x 0.15)
    assert other["steps"] == "300" and other["Δ ADE / CV"] == "+0.250 [-1.656, +2.156], n=2" and base["Δ ADE / CV"] == "–"
    assert other["CL score"] == "0.200" and other["Δ CL score"] == "-0.250 [-2.156, +1.656], n=2"  # closed loop too
    assert base["CL stuck"] == "0.050" and base["CL red light"] == "–"  # what each failed by
    assert "stride 4 instead of 8" in what["stride_4"]  # what it changes: the shape file's own comment


def test_a_lever_swept_at_another_setting_keeps_a_row_of_its_own(tmp_path):
    """Two recipe sweeps pooled (`--parent X --parent Y`), the second with `data.train.departures=0.15` on its
    command line: its runs of `departures` are a row of their own, named by that setting, not pooled with the
    first's; where it writes (tracking.root) names nothing."""
    from ablate.report.cli import main
    from ablate.tracking import TrackingConfig, end_run, job_run, open_store, start_parent

    store = open_store(TrackingConfig(root=str(tmp_path)))
    commands = ["experiment=recipe recipe=default,departures variant=A tracking.root=runs/recipe",
                "experiment=recipe recipe=departures variant=A data.train.departures=0.15 tracking.root=runs/recipe"]
    parents = []
    for i, command in enumerate(commands):
        parents.append(start_parent(store, "recipe", {"ablate.overrides": command}))
        for lever in ("default", "departures") if i == 0 else ("departures",):
            tags = {"ablate.variant": "A", "ablate.seed": "0", "ablate.choice.recipe": lever}
            with job_run(store, f"A-{lever}", tags, parents[-1]) as run:
                run.log_metrics({"val.ade_ratio": 0.4 + (lever != "default") * 0.05 + i * 0.01}, 1)
        end_run(store, parents[-1])
    out = tmp_path / "recipe.md"
    assert main(["--root", str(tmp_path), "--recipe", str(out), "--parent", parents[0], "--parent", parents[1]]) == 0
    what, rows = study_rows(out.read_text())
    assert list(what) == ["default", "departures", "departures · data.train.departures=0.15"]
    assert rows["departures", "A"]["ADE / CV"] == "0.450 (n=1)"
    assert rows["departures · data.train.departures=0.15", "A"]["ADE / CV"] == "0.460 (n=1)"
    assert what["departures · data.train.departures=0.15"].endswith("; here with data.train.departures=0.15")


def test_a_bundle_exported_from_two_sweeps_holds_the_runs_of_both(tmp_path):
    """`ablate-report --export-bundle FOLDER --parent X --parent Y`: every parent's runs, not the first's alone."""
    from ablate.report.bundle import load
    from ablate.report.cli import main
    from ablate.tracking import TrackingConfig, end_run, job_run, open_store, start_parent

    store = open_store(TrackingConfig(root=str(tmp_path)))
    parents = []
    for variants, seed in (("BC", 0), ("B", 1)):
        parent = start_parent(store, "attention", {})
        for v in variants:
            tags = {"ablate.variant": v, "ablate.seed": str(seed), "ablate.config_hash": f"{v}{seed}", "ablate.config_key": v,
                    **({"ablate.job.machine": "EPYC, AVX512, torch 2"} if seed else {})}
            with job_run(store, f"{v}-seed{seed}", tags, parent) as run:
                run.log_metrics({"test.ade": 0.2}, 1)
        end_run(store, parent)
        parents.append(parent)
    assert main(["--root", str(tmp_path), "--export-bundle", str(tmp_path / "b"), "--parent", parents[0],
                 "--parent", parents[1]]) == 0
    runs = load(tmp_path / "b").runs
    assert sorted((r["variant"], r["seed"], r["machine"]) for r in runs) == [
        ("B", 0, "unknown"), ("B", 1, "EPYC, AVX512, torch 2"), ("C", 0, "unknown")]  # a run from before the tag
    from ablate.report.bundle import machines

    assert machines(runs) == "Trained on `EPYC, AVX512, torch 2` (1 run); 2 runs from before the machine was recorded."
    assert machines([r for r in runs if r["seed"] == 0]) == ""  # none recorded: nothing said


def test_the_recipe_table_outlives_its_store_and_grows_by_sweeps_in_its_bundle(tmp_path):
    """`ablate-report --recipe PATH --bundle FOLDER --parent X`: the sweep's runs join the bundle, and the table is
    the bundle's. With the store gone, `--bundle FOLDER` alone writes the same table; a sweep in a new store joins
    it, its rows beside the old ones; a run a later sweep reused counts once; an ablate-drive that logged to the
    run after the reuse is read from the run that computed it."""
    import shutil

    from ablate.report.bundle import export
    from ablate.report.cli import main
    from ablate.tracking import RunTracker, TrackingConfig, end_run, job_run, open_store, reuse_run, start_parent

    def sweep(root, command, runs):
        store = open_store(TrackingConfig(root=str(root)))
        parent = start_parent(store, "recipe", {"ablate.overrides": command, "ablate.git_commit": "c0ffee"})
        ids = []
        for lever, variant, seed, ratio in runs:
            tags = {"ablate.variant": variant, "ablate.seed": str(seed), "ablate.choice.recipe": lever,
                    "ablate.config_hash": f"{lever}{variant}{seed}{command.count('=')}", "ablate.config_key": lever + variant,
                    "ablate.git_commit": f"{root.name}0123456789"}
            with job_run(store, f"{variant}-{lever}-seed{seed}", tags, parent) as run:
                run.log_metrics({"val.ade_ratio": ratio}, 1)
                ids.append(run.run_id)
        return store, parent, ids

    store, first, ids = sweep(tmp_path / "one", "experiment=recipe recipe=default,dagger variant=A seed=0,1",
                              [("default", "A", 0, 0.40), ("default", "A", 1, 0.42), ("dagger", "A", 0, 0.30)])
    end_run(store, first)
    again = start_parent(store, "recipe", {"ablate.overrides": "experiment=recipe recipe=dagger variant=A seed=0"})
    reuse_run(store, ids[2], "A-dagger-seed0", {"ablate.variant": "A", "ablate.seed": "0", "ablate.choice.recipe": "dagger",
                                                "ablate.config_hash": "daggerA04", "ablate.reused_run": ids[2]}, again)
    end_run(store, again)
    tracker = RunTracker(store, ids[2], flush_every=1000)  # ablate-drive --parent, after the reuse
    tracker.log_metrics({"val.closed_loop.score": 0.9}, 2)
    tracker.flush()
    assert export(store, [again], samples=False).runs[0]["metrics"]["val.closed_loop.score"] == 0.9
    bundle, out = tmp_path / "recipe", tmp_path / "recipe.md"
    assert main(["--root", str(tmp_path / "one"), "--recipe", str(out), "--parent", first, "--parent", again,
                 "--bundle", str(bundle)]) == 0
    rows = lambda: study_rows(out.read_text())[1]
    before = out.read_text()
    assert rows()["default", "A"]["ADE / CV"] == "0.410 (0.400–0.420, n=2)"
    assert rows()["dagger", "A"]["ADE / CV"] == "0.300 (n=1)"  # the reused child: once
    assert rows()["dagger", "A"]["CL score"] == "0.900" and rows()["dagger", "A"]["commit"] == "one0123"  # what trained it
    assert f"Generated by `ablate-report --recipe {out} --bundle {bundle}` from `ablate-train experiment=recipe " \
           f"recipe=default,dagger variant=A seed=0,1` (parent run `{first}`, git commit `c0ffee`)" in before
    shutil.rmtree(tmp_path / "one")
    out.unlink()
    assert main(["--recipe", str(out), "--bundle", str(bundle)]) == 0
    assert out.read_text() == before
    store, second, _ = sweep(tmp_path / "two", "experiment=recipe recipe=dagger variant=F trainer.steps=3000",
                             [("dagger", "F", 0, 0.35)])
    end_run(store, second)
    assert main(["--root", str(tmp_path / "two"), "--recipe", str(out), "--parent", second, "--bundle", str(bundle)]) == 0
    assert list(rows()) == [("default", "A"), ("dagger", "A"), ("dagger · trainer.steps=3000", "F")]
    assert rows()["default", "A"]["ADE / CV"] == "0.410 (0.400–0.420, n=2)"
    assert first in out.read_text() and second in out.read_text()
    assert main(["--recipe", str(out), "--bundle", str(tmp_path / "none")]) == 2  # no bundle there, no sweep: refused

def test_open_loop_against_closed_loop_is_a_rank_correlation_with_its_interval():
    """Across the runs: validation ADE against the closed-loop score. A planted monotone relation gives rho = -1
    (and an interval that cannot cross 0); a run without both metrics does not count; too few runs, no line."""
    from ablate.report.table import MIN_RUNS_RANKED, Report, open_vs_closed

    runs = [{"val.ade": 1.0 + i / 10, "closed_loop.score": 0.9 - i / 20} for i in range(8)] + [{"val.ade": 5.0}]
    text = open_vs_closed(Report({}, [], per_run=runs))
    line = next(ln for ln in text.splitlines() if "test scenes" in ln)
    assert "8 runs: Spearman's ρ -1.00 (95 % bootstrap interval [-1.00, -1.00]" in line
    assert "validation scenes" not in text  # no run drove them
    noisy = [{"val.ade": float(a), "closed_loop.score": float(b)} for a, b in zip(range(12), [5, 1, 4, 9, 2, 6, 5, 3, 5, 8, 3, 1])]
    lo, hi = (float(x) for x in open_vs_closed(Report({}, [], per_run=noisy)).split("[")[1].split("]")[0].split(", "))
    assert lo < 0 < hi  # a weak relation over 12 runs: its interval says so
    assert open_vs_closed(Report({}, [], per_run=runs[: MIN_RUNS_RANKED - 1])) == ""


def test_attention_stability_across_seeds_pairs_the_maps_by_scene(tmp_path):
    """Two seeds whose maps agree (kept in another scene order) rank alike (1); a third with unrelated maps does not;
    the bundle written and read back keeps the maps."""
    import numpy as np

    from ablate.report.bundle import Bundle, load, save
    from ablate.report.render import stability

    rng = np.random.default_rng(0)
    maps = rng.random((8, 6, 6)).astype(np.float16)
    scenes = np.arange(100, 108)
    order = rng.permutation(8)
    samples = {"h0": {"scene": scenes, "ade": np.ones(8), "attention_map": maps},
               "h1": {"scene": scenes[order], "ade": np.ones(8), "attention_map": maps[order]},
               "h2": {"scene": scenes, "ade": np.ones(8), "attention_map": rng.random((8, 6, 6)).astype(np.float16)}}
    runs = [{"name": f"F-seed{s}", "label": "F", "variant": "F", "seed": str(s), "status": "FINISHED", "run_id": f"r{s}",
             "error": "", "source_id": f"r{s}", "metrics": {}, "config_hash": f"h{s}", "config_key": "k"} for s in range(3)]
    b = Bundle(runs, samples)
    save(b, tmp_path / "b")
    text = stability(load(tmp_path / "b"))
    row = next(ln for ln in text.splitlines() if ln.startswith("| F |"))
    _, label, seeds, pairs, mean, spread, _ = (c.strip() for c in row.split("|"))
    assert (seeds, pairs) == ("3", "3") and spread.endswith("1.000")  # seeds 0 and 1: the same maps
    assert float(mean) < 0.5  # two of the three pairs are unrelated
    assert stability(Bundle(runs[:1], {"h0": samples["h0"]})) == ""  # one seed: nothing to compare


def test_a_log_s_runs_read_n_a_where_they_cannot_have_a_value_and_dash_where_they_do_not():
    """A run on WOMD (data_source womd) has no cause, counterfactual or deletion metric: its cells say n/a, and the
    caption says why; a world run without attention keeps its "–", and so does a log's run that did not drive (its
    closed loop is log replay)."""
    from ablate.report.table import build, cell, pick

    def rec(label, source, **metrics):
        return {"name": f"{label}-seed0", "label": label, "variant": label, "seed": 0, "status": "FINISHED",
                "run_id": label, "error": "", "source_id": label, "metrics": {"test.ade": 0.5, **metrics},
                "tags": {"ablate.data_source": source}}

    rep = build([rec("A", "womd", **{"test.cause_lift": math.nan}), rec("F", "womd", **{"test.entropy_norm": 0.4}),
                 rec("W", "world")])
    assert [cell(rep, v, "test.cause_lift") for v in "AFW"] == ["n/a", "n/a", "–"]
    assert cell(rep, "F", "test.faithfulness_m") == "n/a" and cell(rep, "F", "test.cf_jsd") == "n/a"
    assert cell(rep, "F", "closed_loop.score") == "–" and cell(rep, "A", "test.entropy_norm") == "–"
    assert "test.cause_lift" in pick(rep) and "closed_loop.score" not in pick(rep)
    assert "n/a: the runs' scenes are logs" in markdown(rep)
    assert "n/a" not in markdown(build([rec("W", "world")]))


def test_a_lever_s_change_pairs_the_seeds_both_rows_have_against_the_default_at_its_own_setting():
    """Δ is paired by seed (a seed only one row has stays out of it) and taken against the default trained at the
    lever's sweep setting where the table has that default (else the plain default); a lever that shares no seed
    with its default shows none."""
    from ablate.report.bundle import Bundle
    from ablate.report.recipe import collect, table

    def run(lever, parent, seed, score):
        return {"status": "FINISHED", "variant": "A", "seed": seed, "config_hash": f"{lever}{parent}{seed}",
                "config_key": lever + parent, "choices": {"recipe": lever}, "parent": parent, "commit": "abcdef0",
                "metrics": {"val.ade_ratio": 0.3, "val.closed_loop.score": score}}

    b = Bundle([run("default", "p", 0, 0.5), run("default", "p", 1, 0.7), run("default", "p", 9, 0.0),
                run("dagger", "p", 0, 0.6), run("dagger", "p", 1, 0.9), run("dagger", "p", 2, 0.1),
                run("default", "long", 0, 0.8), run("dagger", "long", 0, 0.85), run("cosine", "p", 5, 0.9)],
               sweeps={"p": {"overrides": "experiment=recipe", "commit": "c"},
                       "long": {"overrides": "experiment=recipe trainer.steps=3000", "commit": "c"}})
    _, rows = study_rows(table(collect(b)))
    assert rows["dagger", "A"]["Δ CL score"] == "+0.150 [-0.485, +0.785], n=2"  # seeds 0 and 1: +0.1, +0.2
    assert rows["dagger · trainer.steps=3000", "A"]["Δ CL score"] == "+0.050 (n=1)"  # against the 3,000-step default
    assert rows["cosine", "A"]["Δ CL score"] == "–" and rows["default", "A"]["Δ CL score"] == "–"


def test_a_recipe_row_never_pools_two_configurations():
    """The configured recipe before and after a default changed: two config keys under `default`, two rows, each
    named by its key; seeds of one configuration share a row."""
    from ablate.report.bundle import Bundle
    from ablate.report.recipe import collect

    run = lambda key, seed, ratio: {"status": "FINISHED", "variant": "A", "seed": seed, "config_hash": f"{key}{seed}",
                                    "config_key": key, "choices": {"recipe": "default"}, "parent": "p",
                                    "metrics": {"val.ade_ratio": ratio}}
    b = Bundle([run("old0000000", 0, 0.4), run("old0000000", 1, 0.5), run("new0000000", 0, 0.3)],
               sweeps={"p": {"overrides": "experiment=recipe", "commit": "c"}})
    cells = collect(b)
    assert {k: v["val.ade_ratio"] for k, v in cells.items()} == {("default [old00000]", "A"): {0: 0.4, 1: 0.5},
                                                                 ("default [new00000]", "A"): {0: 0.3}}
    b.runs.pop()
    assert list(collect(b)) == [("default", "A")]
