"""`ablate-drive`: the references' table, a trained run rebuilt from its logged config and checkpoint and its
closed-loop metrics logged to it, and one line for each bad input."""

import pytest
import torch
from omegaconf import OmegaConf

from ablate.checkpoint import save_checkpoint
from ablate.config import load
from ablate.drive.cli import main
from ablate.models import build_model
from ablate.tracking import TrackingConfig, job_run, open_store, sweep_children

SMALL = ["model/feature_net=debug", "data.test.n=8"]


def drive(capsys, *argv):
    with pytest.raises(SystemExit) as stop:
        main(list(argv))
        raise SystemExit(0)
    out = capsys.readouterr()
    return stop.value.code, out.out, out.err


def logged_run(root, variant: str, weights_of: str | None = None, parent_id: str | None = None) -> str:
    """A FINISHED run as a job leaves it: its config.yaml and checkpoint/model.pt (of `weights_of`'s model)."""
    store = open_store(TrackingConfig(root=str(root)))
    app = load([f"variant={variant}", *SMALL])
    other = load([f"variant={weights_of or variant}", *SMALL])
    ckpt = root / "model.pt"
    torch.manual_seed(0)
    save_checkpoint(build_model(other.model, other.raster, other.world), ckpt)
    with job_run(store, f"{variant}-seed0", {"ablate.variant": variant, "ablate.label": variant}, parent_id) as run:
        run.log_text(OmegaConf.to_yaml(OmegaConf.structured(app)), "config.yaml")
        run.log_artifact(ckpt, "checkpoint")
    return run.run_id


def test_the_references_drive_and_print_their_table(capsys, tmp_path):
    rc, out, err = drive(capsys, "--policy", "cv", "--scenes", "6", "--horizon", "3", f"tracking.root={tmp_path}")
    assert rc == 0, err
    rows = {line.split("|")[1].strip(): line for line in out.splitlines() if line.startswith("| ") and "policy" not in line}
    assert set(rows) == {"expert", "cv"}
    assert rows["expert"].split("|")[4].strip() == "0.000"  # no at-fault collision
    import csv

    from ablate.drive.rules import RULES

    with open(tmp_path / "drive" / "cv" / "scenes.csv") as f:
        scenes = list(csv.DictReader(f))
    assert len(scenes) == 2 * 6
    for r in scenes:  # the rules a drive broke, by name: exactly those whose column is set
        assert (r["broke"].split("+") if r["broke"] else []) == [k for k in RULES if float(r[k])]


@pytest.mark.slow
def test_the_stress_suites_drive_the_expert_and_the_policy_and_print_their_pass_rates(capsys, tmp_path):
    rc, out, err = drive(capsys, "--policy", "idm", "--scenes", "2", "--horizon", "4", "--suite", "nudge,red_light",
                         "closed_loop.suite_scenes=3", f"tracking.root={tmp_path}")
    assert rc == 0, err
    suites, why = out.split("stress suites")[1].split("why the drives failed")
    assert "| policy | nudge | red_light |" in suites

    def rows(text):
        return {ln.split("|")[1].strip(): [x.strip() for x in ln.split("|")[2:4]] for ln in text.splitlines()
                if ln.startswith("| ") and "policy" not in ln}

    assert set(rows(suites)) == {"expert", "idm"} and rows(suites)["expert"] == ["1.00", "1.00"]
    assert rows(why)["expert"] == ["none", "none"]  # what failed, the commonest first: the expert fails nothing


@pytest.mark.slow  # 8 panel scenes driven for the strips, besides the run's own: about 20 s
def test_a_trained_run_drives_and_its_metrics_are_logged_to_it(capsys, tmp_path):
    run_id = logged_run(tmp_path, "F")
    rc, out, err = drive(capsys, "--policy", run_id, "--scenes", "3", "--horizon", "2", "--suite", "recover",
                         "closed_loop.suite_scenes=2", f"tracking.root={tmp_path}")
    assert rc == 0, err
    assert "| F | 3 |" in out and "stress suites" in out
    store = open_store(TrackingConfig(root=str(tmp_path)))
    m = store.client.get_run(run_id).data.metrics
    assert {"closed_loop.score", "closed_loop.collision_at_fault", "closed_loop_ref.expert.score",
            "closed_loop_ref.cv.score", "closed_loop_ref.idm.score", "time.closed_loop_scene_s_per_s",
            "closed_loop.suite.recover.pass", "closed_loop_ref.idm.suite.recover.pass"} <= set(m)
    assert m["closed_loop_ref.expert.suite.recover.pass"] == 1.0 and m["closed_loop.suite.recover.scenes"] == 2
    assert m["closed_loop_ref.expert.collision_at_fault"] == 0.0
    logged = {a.path for a in store.client.list_artifacts(run_id, "closed_loop")}
    assert {"closed_loop/scenes.csv", "closed_loop/attention.csv", "closed_loop/drives.json", "closed_loop/drives"} <= logged
    strips = {a.path for a in store.client.list_artifacts(run_id, "closed_loop/drives")}
    assert sorted(p.rsplit(".", 1)[1] for p in strips) == ["gif"] * 8 + ["png"] * 8  # one of each per scenario kind


def swept_run(root) -> str:
    """A sweep's parent with one FINISHED child of A: the parent's id."""
    with job_run(open_store(TrackingConfig(root=str(root))), "sweep", {"ablate.role": "sweep"}) as parent:
        logged_run(root, "A", parent_id=parent.run_id)
    return parent.run_id


@pytest.mark.slow
def test_on_validation_the_controller_previews_are_compared_and_logged_to_no_run(capsys, tmp_path):
    parent = swept_run(tmp_path)
    doc = tmp_path / "docs" / "controller.md"
    rc, out, err = drive(capsys, "--parent", parent, "--label", "A", "--split", "val", "--track-step", "3,1", "--scenes", "2",
                         "--horizon", "2", "--doc", str(doc), f"tracking.root={tmp_path}")
    assert rc == 0, err
    rows = [ln.split("|")[1:-1] for ln in out.splitlines() if ln.startswith("| ") and "track_step" not in ln]
    assert [[c.strip() for c in r[:3]] for r in rows] == [["A", "0", "1"], ["A", "0", "3"]]
    assert "first 2 validation scenes" in out
    assert all(0.0 <= float(r[3].strip("* ")) <= 1.0 for r in rows)  # the score of one seed, no SD
    text = doc.read_text()
    assert f"`ablate-drive --parent {parent} --label A --split val --track-step 1,3 --scenes 2 --doc {doc}" in text
    assert "| A | 0 | 1 |" in text
    store = open_store(TrackingConfig(root=str(tmp_path)))
    (child,) = sweep_children(store, parent)
    assert not [k for k in store.client.get_run(child.run_id).data.metrics if "closed_loop" in k]  # a what-if: no record


@pytest.mark.slow
def test_on_validation_a_stress_suite_is_built_from_the_validation_seeds_and_tabulated(capsys, tmp_path, monkeypatch):
    """`--split val --suite stop_sign`: each row's pass rate beside its closed-loop metrics, the suite's scenes from
    the validation seeds (a setting chosen there never sees the test scenes); without --suite none is driven."""
    from ablate.config import load
    from ablate.drive import suites

    built = []
    specs = suites.specs
    monkeypatch.setattr(suites, "specs", lambda name, world, first, n: built.append((name, first)) or specs(name, world, first, n))
    parent = swept_run(tmp_path)
    args = ["--parent", parent, "--split", "val", "--scenes", "2", "--horizon", "2", f"tracking.root={tmp_path}",
            "closed_loop.suite_scenes=2"]
    rc, out, err = drive(capsys, *args, "--suite", "stop_sign")
    assert rc == 0, err
    head = next(ln for ln in out.splitlines() if "track_step" in ln)
    assert head.rstrip(" |").endswith("| suite stop_sign")
    (row,) = [ln for ln in out.split("suite <name>")[0].splitlines() if ln.startswith("| A |")]
    assert 0.0 <= float(row.strip(" |").split("|")[-1]) <= 1.0
    assert built == [("stop_sign", load([]).data.val.seed_start)]
    why = out.split("Why the drives failed")[1]
    assert "| row | track_step | stop_sign |" in why and next(ln for ln in why.splitlines() if ln.startswith("| A | 5 |"))
    rc, out, err = drive(capsys, *args)
    assert rc == 0 and "suite" not in out and len(built) == 1, err


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> dict[str, str]:
    """One store for the bad inputs that read one: a sweep's parent with a FINISHED child of A, and a run of A whose
    checkpoint is F's (made once: each store's creation costs seconds)."""
    root = tmp_path_factory.mktemp("store")
    return {"root": f"tracking.root={root}", "parent": swept_run(root), "mismatch": logged_run(root, "A", weights_of="F")}


@pytest.mark.parametrize("case, want", [
    ("preview_on_test", "done on validation: add --split val"),
    ("val_reference", "--split val compares trained runs"),
    ("preview_not_int", "--track-step '2,x': give whole numbers of steps"),
    ("no_row", "have no row 'Z'; their rows: A"),
    ("unknown", "no run deadbeef in"),
    ("zero", "closed_loop.scenes must be >= 1, got 0"),
    ("too_many", "exceeds the test split's 8 scenes"),
    ("mismatch", "checkpoint does not fit the model its config builds"),
    ("parent", "has no FINISHED trained child"),
    ("suite", "closed_loop.suites: unknown suite 'nudgee'; choose from nudge, recover"),
])
def test_bad_input_gets_one_line_and_exit_2(capsys, tmp_path, store, case, want):
    root, stored = f"tracking.root={tmp_path}", store["root"]
    argv = {"unknown": ["--policy", "deadbeef", stored],
            "zero": ["--policy", "cv", "--scenes", "0", root],
            "too_many": ["--policy", "expert", "--scenes", "9", "data.test.n=8", root],
            "mismatch": ["--policy", store["mismatch"], "--scenes", "2", stored],
            "parent": ["--parent", "feedface", stored],
            "suite": ["--policy", "cv", "--suite", "nudgee", root],
            "preview_on_test": ["--policy", "cv", "--track-step", "2,3", root],
            "val_reference": ["--policy", "cv", "--split", "val", root],
            "preview_not_int": ["--parent", "feedface", "--split", "val", "--track-step", "2,x", root],
            "no_row": ["--parent", store["parent"], "--label", "Z", "--split", "val", stored]}[case]
    rc, out, err = drive(capsys, *argv)
    last = err.strip().splitlines()[-1]  # (MLflow logs its store's creation above it)
    assert rc == 2 and last.startswith("ablate-drive: ") and want in last, err
