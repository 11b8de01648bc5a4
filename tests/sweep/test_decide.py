"""`ablate-decide`: rounds of seeds until the claims are decided, a bundle that survives kill -9, claims from the
bundle identical to the claims from the store."""

import itertools
import json
import os
import signal
from pathlib import Path

import pytest

from ablate.config import ConfigError, run_label
from ablate.preflight import expand
from ablate.report.bundle import export, load, save
from ablate.report.claims import load_config, markdown
from ablate.report.render import claims
from ablate.sweep import decide
from ablate.sweep.decide import StudyError, parse
from ablate.tracking import TrackingConfig, open_store, sweeps
from helpers.process import Running
from helpers.train import TINY

ROOT = Path(__file__).resolve().parents[2]

# cv_ade is constant velocity's, the same for every variant: its claim stays undecided, so the study runs to
# max_seeds whatever the tiny models' ADE says
CLAIMS = """alpha: 0.05
min_seeds: 3
spending: pocock
sesoi:
  ade: {value: 0.02, reason: "test"}
claims:
  - {claim: "B's ADE is worse than A's", metric: ade, a: B, b: A, kind: greater, family: primary, paper: "x"}
  - {claim: "constant velocity is no worse for B", metric: cv_ade, a: B, b: A, kind: noninferior, margin: 0.0}
"""


def study(tmp: Path) -> list[str]:
    (tmp / "claims.yaml").write_text(CLAIMS)
    return ["experiment=smoke", "max_seeds=4", "seeds_per_round=1", f"bundle={tmp}/bundle", f"root={tmp}/runs",
            f"claims={tmp}/claims.yaml", f"data.root={tmp}/cache", *TINY, "closed_loop.enabled=false",
            "interpret.enabled=false", f"hydra.sweep.dir={tmp}/sweeps/" + "${now:%H-%M-%S-%f}"]


def test_the_study_refuses_what_it_chooses_itself_and_bad_settings():
    with pytest.raises(StudyError, match="experiment="):
        parse(["max_seeds=4"])
    with pytest.raises(StudyError, match="chooses the variants and seeds"):
        parse(["experiment=ablation", "seed=0,1"])
    with pytest.raises(StudyError, match="not a number"):
        parse(["experiment=ablation", "max_seeds=many"])


def test_a_study_computed_by_other_code_is_refused_before_anything_trains(tmp_path):
    """Its new rounds could not be paired with its old ones (report.render.MixedCode): the study says which commit
    to continue it from, into this bundle (the commit's own copy of it is older), unless any_code=true pairs them on
    purpose."""
    from ablate.identity import code_digest
    from ablate.report.bundle import Bundle

    def bundle(code: str, **study) -> Bundle:
        return Bundle(runs=[{"status": "FINISHED", "code": code, "commit": "45a5653665ed" + "0" * 28}], study=study)

    with pytest.raises(StudyError, match=rf"computing digest 000000000000 at commit 45a5653665ed.*git worktree add "
                                         rf"\.\./study 45a5653665ed.*bundle={tmp_path}, so that the new runs join"):
        decide.same_code(bundle("0" * 12), tmp_path)
    decide.same_code(bundle("0" * 12, any_code=True), tmp_path)  # on purpose
    decide.same_code(bundle(code_digest()), tmp_path)  # this checkout's own
    decide.same_code(Bundle(), tmp_path)  # a new study


def test_a_study_trained_at_another_configuration_is_refused_before_anything_trains(tmp_path):
    """A changed default of conf/ gives the study's rows new config keys: their runs could never join the bundle.
    The study says so, and which commit trained the bundle's runs, before it trains."""
    from ablate.config import resolved
    from ablate.identity import config_key
    from ablate.report.bundle import Bundle

    overrides = ["experiment=smoke", "trainer.steps=3", "hydra.sweep.dir=/tmp/x"]
    s = parse([*overrides, f"bundle={tmp_path}"])

    def bundle(key: str) -> Bundle:
        return Bundle(runs=[{"status": "FINISHED", "label": "B · recipe=sequential_init", "variant": "B",
                             "config_key": key, "commit": "45a5653665ed" + "0" * 28}])

    mine = config_key(resolved(["experiment=smoke", "trainer.steps=3", "variant=B", "recipe=sequential_init"]))
    decide.same_config(bundle(mine), s)  # the same configuration: the study goes on
    decide.same_config(Bundle(), s)  # a new study
    with pytest.raises(StudyError, match=rf"runs of B · recipe=sequential_init were trained at another configuration "
                                         rf".*config key {'0' * 16}, now {mine}.*git worktree add \.\./study 45a5653665ed"
                                         rf".*bundle={tmp_path}"):
        decide.same_config(bundle("0" * 16), s)
    with pytest.raises(StudyError, match="another configuration"):  # a default changed: trainer.steps, here
        decide.same_config(bundle(mine), parse(["experiment=smoke", f"bundle={tmp_path}"]))


def test_a_row_label_trains_runs_labelled_as_that_row(monkeypatch):
    """A claim's side may be a row of its own (`B · recipe=sequential_init`): the study's ablate-train call gives its
    runs that label, as the sweep's jobs compute it (run_label over the job's overrides and the swept keys)."""
    calls: list[list[str]] = []
    monkeypatch.setattr(decide.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    decide._train(parse(["experiment=ablation"]), {"B · recipe=sequential_init": [0, 1], "A · recipe=sequential_init": [0, 1],
                                                   "B": [2], "B · attention=atrous": [2]})
    got = []
    for cmd in calls:
        fixed, _, swept = expand(cmd[3:])
        keys = {v[0].partition("=")[0] for v in swept} | {"variant", "seed"}  # and experiment=ablation's params
        got.append(sorted({run_label([*fixed, *job], keys)[0] for job in itertools.product(*swept)}))
    assert got == [["A · recipe=sequential_init", "B · recipe=sequential_init"], ["B"], ["B · attention=atrous"]]
    assert [c[c.index("-m") + 1:] for c in calls][0][-3] == "variant=B,A"  # in the order the claims name them
    cfg = load_config(ROOT / "conf" / "claims" / "variance.yaml")  # and a first round plans them in that order
    assert list(decide.plan_round(None, {}, cfg, 6, 6)) == ["B", "A", "E", "D", *(f"{v} · recipe={r}" for r in (
        "sequential_init", "average_last") for v in "BAED")]
    assert decide.label_overrides("F · attention=atrous trainer.steps=5") == ["variant=F", "model/attention=atrous", "trainer.steps=5"]
    with pytest.raises(ConfigError, match="not key=value"):
        decide.label_overrides("B · atrous")


@pytest.mark.slow
def test_a_study_killed_mid_round_resumes_from_its_bundle_and_its_claims_match_the_store(tmp_path):
    args = study(tmp_path)
    first = Running(tmp_path, args, module="ablate.sweep.decide")
    assert first.wait_for("ablate-decide: round 2", 600), first.output[-3000:]
    os.killpg(first.proc.pid, signal.SIGKILL)  # mid-round: the bundle holds round 1, the store whatever finished
    first.finish()
    b = load(tmp_path / "bundle")
    assert [sorted(x) for x in b.looks] == [["A", "B"]] and b.looks[0] == {"A": [0, 1, 2], "B": [0, 1, 2]}
    again = Running(tmp_path, args, module="ablate.sweep.decide")
    assert again.finish(600) == 0, again.output[-3000:]
    assert "stop: the undecided claims have max_seeds=4 seeds" in again.output
    b = load(tmp_path / "bundle")
    assert len(b.finished()) == 8 and [x["A"] for x in b.looks] == [[0, 1, 2], [0, 1, 2, 3]]
    assert len({r["config_hash"] for r in b.finished()}) == 8 and len({r["config_key"] for r in b.finished()}) == 2
    # nothing trained twice: one trained (not reused) FINISHED run per configuration and seed
    store = open_store(TrackingConfig(root=str(tmp_path / "runs")))
    trained = [r for r in store.client.search_runs([store.experiment_id], "attributes.status = 'FINISHED'")
               if r.data.tags.get("ablate.config_hash") and "ablate.reused_run" not in r.data.tags]
    assert len(trained) == 8 == len({r.data.tags["ablate.config_hash"] for r in trained})
    # the claims from the committed bundle and from the store (the same runs, the study's looks) to the last digit
    fresh = export(store, sweeps(store))
    fresh.looks, fresh.study = b.looks, b.study
    from_store, from_bundle = claims(fresh), claims(b)
    assert [r.per_seed for r in from_store[1]] == [r.per_seed for r in from_bundle[1]]
    assert markdown(from_store[1], from_store[0]) == markdown(from_bundle[1], from_bundle[0])
    assert [r.verdict for r in from_bundle[1]][1] == "inconclusive"
    # a bundle saved again reads back the same
    save(fresh, tmp_path / "again")
    assert json.loads((tmp_path / "again" / "study.json").read_text())["looks"] == b.looks


@pytest.mark.slow
def test_a_round_cut_short_keeps_its_finished_runs_in_the_bundle(tmp_path):
    """The store may not survive what stops a study (a batch job's time limit, a lost machine): while a round trains its
    finished runs join the bundle, with no look until the round is whole, and the study resumed trains the rest."""
    args = [*study(tmp_path), "save_every_s=2"]
    first = Running(tmp_path, args, module="ablate.sweep.decide")
    assert first.wait_for("finished runs kept in", 600), first.output[-3000:]
    os.killpg(first.proc.pid, signal.SIGKILL)
    first.finish()
    kept = load(tmp_path / "bundle")
    assert kept.finished() and kept.looks == []  # runs kept, no look: round 1 was not whole
    assert len(kept.finished()) < 6
    import shutil

    shutil.rmtree(tmp_path / "runs")  # the store is gone: the bundle alone carries the study on
    again = Running(tmp_path, [*args, "max_seeds=3"], module="ablate.sweep.decide")
    assert again.finish(600) == 0, again.output[-3000:]
    b = load(tmp_path / "bundle")
    assert b.looks == [{"A": [0, 1, 2], "B": [0, 1, 2]}] and len(b.finished()) == 6
    trained = {r["config_hash"] for r in b.finished()}
    assert {r["config_hash"] for r in kept.finished()} <= trained  # the kept runs were not trained again
