"""Results bundles: whole on disk, read back exactly, one configuration per label, joins only what they lack."""

import numpy as np
import pytest

from ablate.report import variance
from ablate.report.bundle import Bundle, load, save
from ablate.report.claims import load_config
from ablate.report.render import CLAIMS, claims, render
from ablate.report.table import build

SCENES = np.arange(100, 140)


def record(variant: str, seed: int, key: str | None = None, status: str = "FINISHED", recipe: str = "default"):
    return {"name": f"{variant}-seed{seed}", "variant": variant, "seed": seed, "status": status, "error": "",
            "metrics": {"test.ade": 0.2 + seed / 100, "val.ade_ratio": 0.4 + seed / 100}, "run_id": f"r{variant}{seed}{recipe}", "source_id": f"r{variant}{seed}",
            "config_hash": f"{variant}{seed}{recipe}", "config_key": key or f"{variant}{recipe}", "commit": "abc",
            "choices": {"variant": variant, "recipe": recipe}, "start_ms": 0, "end_ms": 120_000, "threads": 1}


def synthetic(recipes=("default",), seeds=range(4), rng_seed=0) -> Bundle:
    rng = np.random.default_rng(rng_seed)
    b = Bundle()
    for recipe in recipes:
        for s in seeds:
            for v, shift in (("A", 0.0), ("B", 0.01), ("D", 0.0), ("E", 0.0)):
                r = record(v, s, recipe=recipe)
                x = {"ade": rng.normal(0.3 + shift, 0.05, len(SCENES)).astype(np.float32), "scene": SCENES,
                     "fde": rng.normal(0.6, 0.1, len(SCENES)).astype(np.float32),
                     "collision_m2": rng.uniform(0, 0.01, len(SCENES)).astype(np.float32),
                     "entropy_norm": rng.uniform(0.4, 0.9, len(SCENES)).astype(np.float32),
                     "kind": np.zeros(len(SCENES), np.float32)}
                b.add([r], {r["config_hash"]: x})
    return b


def test_a_bundle_reads_back_exactly_and_gives_the_same_claims(tmp_path):
    b = synthetic()
    b.looks = [{"A": [0, 1, 2], "B": [0, 1, 2]}]
    save(b, tmp_path / "b")
    again = load(tmp_path / "b")
    assert again.runs == sorted(b.runs, key=lambda r: (r["variant"], r["seed"] is None, r["seed"], r["config_hash"]))
    assert again.looks == b.looks and set(again.samples) == set(b.samples)
    assert all(np.array_equal(again.samples[h][k], b.samples[h][k]) for h in b.samples for k in b.samples[h])
    assert render(build(again.runs), again).claims == render(build(b.runs), b).claims != ""
    assert [r.per_seed for r in claims(again)[1]] == [r.per_seed for r in claims(b)[1]]


def test_runs_since_a_study_s_last_look_are_named_as_not_yet_in_a_verdict():
    """A study resumed across machines: a round half done is in the bundle (its runs join as they finish); the
    claims' note names those runs, which count in the effects but in no verdict until their round ends."""
    from ablate.report.bundle import study_note

    b = synthetic(seeds=range(4))
    b.study, b.looks = {"max_seeds": 12}, [{v: [0, 1, 2] for v in "ABDE"}]
    assert "4 run(s) since the last look (A 3, B 3, D 3, E 3): in the effects" in study_note(b)
    b.looks.append({v: [0, 1, 2, 3] for v in "ABDE"})
    assert "since the last look" not in study_note(b) and "A study of 2 look(s)" in study_note(b)
    b.looks.pop()
    rep = render(build(b.runs), b)
    assert "4 run(s) since the last look" in rep.claims
    at_look = Bundle([r for r in b.runs if r["seed"] < 3], b.samples, b.looks, b.study)
    now, then = claims(b)[1], claims(at_look)[1]
    assert [(r.verdict, r.tests) for r in now] == [(r.verdict, r.tests) for r in then]  # tested at the look's 3 seeds
    assert [len(r.seeds) for r in now] != [len(r.seeds) for r in then]  # the effects have the fourth


def test_a_bundle_joins_only_what_it_lacks_and_refuses_two_configurations_under_one_label():
    b = synthetic(seeds=range(2))
    assert b.add([record("A", 0)], {}) == 0  # finished already
    assert b.add([record("A", 9, key="elsewhere")], {}, only_known=True) == 0  # another configuration under A
    assert b.add([record("A", 9)], {}, only_known=True) == 1
    assert b.add([record("C", 0)], {}, only_known=True) == 1  # a label the bundle lacks joins
    assert b.cpu_minutes()["A"] == pytest.approx(2.0)
    assert b.add([record("A", 7)], {}) == 1 and 7 not in b.by_label()["A"]  # kept before its samples could be read
    assert b.add([record("A", 7)], {"A7default": {"ade": np.zeros(40), "scene": SCENES}}) == 1  # they join later
    assert 7 in b.by_label()["A"] and b.add([record("A", 7)], {"A7default": {"ade": np.ones(40), "scene": SCENES}}) == 0
    b.add([record("B", 5, key="B-other")], {"B5default": {"ade": np.zeros(40), "scene": SCENES}})
    with pytest.raises(ValueError, match="two configurations are labelled B"):
        b.by_label()


def test_rows_and_claims_are_keyed_by_configuration_not_by_variant():
    from ablate.report.claims import Claim, ClaimsConfig, Sesoi, evaluate_claims

    rng = np.random.default_rng(1)
    b = Bundle()
    for s in range(4):
        for label, shift in (("B · attention=atrous", 0.0), ("B · attention=local", 0.05)):
            r = {**record("B", s, key=label), "label": label, "config_hash": f"{label}{s}", "run_id": f"{label}{s}"}
            b.add([r], {r["config_hash"]: {"ade": rng.normal(0.3 + shift, 0.01, len(SCENES)), "scene": SCENES}})
    rep = build(b.runs)
    assert sorted(rep.rows) == ["B · attention=atrous", "B · attention=local"]  # two rows, not one B of n = 8
    assert all(rep.rows[k]["test.ade"].n == 4 for k in rep.rows) and rep.base == "B · attention=atrous"
    runs = b.by_label()
    claim = Claim("local is worse", "ade", "B · attention=local", "B · attention=atrous", "greater", family="primary")
    (res,) = evaluate_claims(runs, ClaimsConfig(claims=[claim], sesoi={"ade": Sesoi(0.02, "test")}), ("cruise",))
    assert res.verdict == "holds" and res.effect == pytest.approx(0.05, abs=0.01)


def test_one_label_of_two_configurations_keeps_two_rows():
    a, b = record("B", 0, key="k1" * 8), record("B", 1, key="k2" * 8)
    rep = build([a, b])
    assert sorted(rep.rows) == ["B [k1k1k1k1]", "B [k2k2k2k2]"]  # no run joins another configuration's row


def test_a_damaged_bundle_is_refused_in_one_line(tmp_path):
    save(synthetic(), tmp_path / "b")
    (tmp_path / "b" / "samples.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="unreadable"):
        load(tmp_path / "b")
    with pytest.raises(FileNotFoundError, match="not a results bundle"):
        load(tmp_path / "nothing")


def test_the_variance_table_has_a_row_per_lever_and_effect():
    """conf/claims/variance.yaml's rows, over a bundle whose lever runs carry their row labels."""
    b = synthetic(recipes=("default", "sequential_init"))
    for r in b.runs:
        if r["choices"]["recipe"] != "default":
            r["label"] = f"{r['variant']} · recipe={r['choices']['recipe']}"
    text = variance.table(b, load_config(CLAIMS.parent / "variance.yaml"))
    rows = [ln.split(" | ") for ln in text.splitlines()[2:]]
    assert [(r[0].strip("| "), r[1]) for r in rows] == [
        ("default", "B − A in ADE"), ("default", "E − D in S/log l"), ("sequential_init", "B − A in ADE"),
        ("sequential_init", "E − D in S/log l"), ("average_last", "B − A in ADE"), ("average_last", "E − D in S/log l")]
    assert rows[0][5] == rows[1][5] == "1.00"  # the default's SD against itself
    assert rows[2][2] == "4" and rows[2][5] != "1.00"  # the lever's own runs, against the default's SD
    assert rows[4][2] == "0" and rows[4][3] == "–"  # a lever not yet trained reads as such
    assert rows[0][8] == "0.415, 0.415, 0.415, 0.415 |" and rows[4][8] == "–, –, –, – |"  # validation ADE / CV, seeds 0-3


def test_the_variance_document_says_which_levers_are_still_to_be_trained(tmp_path):
    """`ablate-report --variance`: a study under way says that its empty rows are to come and how; a whole one not."""
    from ablate.report.cli import main

    for recipes, unfinished in ((("default",), True), (("default", "sequential_init", "average_last"), False)):
        b = synthetic(recipes=recipes)
        for r in b.runs:
            if r["choices"]["recipe"] != "default":
                r["label"] = f"{r['variant']} · recipe={r['choices']['recipe']}"
        save(b, tmp_path / "b")
        assert main(["--variance", str(tmp_path / "variance.md"), "--bundle", str(tmp_path / "b")]) == 0
        text = (tmp_path / "variance.md").read_text()
        assert "claims=conf/claims/variance.yaml bundle=" in text and text.count("| default |") == 2
        assert ("still to be trained" in text) == unfinished


def test_faithfulness_per_kind_averages_each_run_s_deletion_scenes_then_the_seeds():
    from ablate.data.config import SAMPLE_KINDS
    from ablate.report.render import faithfulness_by_kind

    b = synthetic(seeds=range(2))
    assert faithfulness_by_kind(b) == ""  # no run deleted anything
    cruise, turn = SAMPLE_KINDS.index("cruise"), SAMPLE_KINDS.index("unprotected_turn")
    for r in b.runs:
        if r["variant"] == "B":
            x = b.samples[r["config_hash"]]
            x["faith_gain_m"] = np.array([0.1, 0.3, 0.5 + r["seed"]], np.float32)
            x["faith_kind"] = np.array([cruise, cruise, turn], np.float32)
    rows = faithfulness_by_kind(b).splitlines()
    assert rows[2] == "| configuration | cruise | unprotected_turn |"
    assert rows[4:] == ["| B | +0.200 ± 0.000 | +1.000 ± 0.707 |"]


def test_runs_of_two_versions_of_the_code_are_shown_and_not_paired_unless_told():
    b = synthetic(seeds=range(3))
    for r in b.runs:
        if r["variant"] == "B":
            r["code"], r["commit"] = "newc0de", "feedbeef"
        else:
            r["code"] = "oldc0de"
    rep = render(build(b.runs), b)
    assert rep.claims.startswith("Not computed: the runs were computed by 2 versions of the code")
    assert "computed by commits (per row): A abc; B feedbeef" in rep.markdown
    assert render(build(b.runs), b, any_code=True).claims.startswith("| family |")


def test_a_results_document_from_a_bundle_alone_creates_no_store(tmp_path, capsys):
    """The panels come from a store only where one is: --root naming an empty folder leaves it empty."""
    from ablate.report.cli import main

    save(synthetic(), tmp_path / "b")
    (tmp_path / "runs").mkdir()
    assert main(["--results", str(tmp_path / "results.md"), "--bundle", str(tmp_path / "b"),
                 "--root", str(tmp_path / "runs")]) == 0
    assert "| primary |" in (tmp_path / "results.md").read_text()
    assert not list((tmp_path / "runs").iterdir())
    assert f"no store for the panels (none under {tmp_path / 'runs'}" in capsys.readouterr().err


def test_a_configuration_trained_again_is_named_as_staying_out_and_stays_out():
    b = Bundle()
    b.add([record("A", 0), record("A", 1, status="RUNNING")], {})
    again = dict(record("A", 0), run_id="rA0-later", commit="def")  # the same config hash, trained again at other code
    replaces = dict(record("A", 1), run_id="rA1-later")  # finishes what the bundle holds unfinished
    new = [again, replaces, record("A", 2), dict(record("A", 3), status="FAILED")]
    assert b.held(new) == [(again, b.runs[0])]
    assert b.add(new, {}) == 3  # A seed 1 replaced, seeds 2 and 3 joined; seed 0's second run stays out
    assert [r["run_id"] for r in b.runs if r["seed"] == 0] == ["rA0default"]
