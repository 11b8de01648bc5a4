"""The job plan as a pure decision, and the owners behind it: resume only this job's own run; orphans end KILLED."""

import os
import subprocess
import sys
import time

import pytest

from ablate.identity import Finished, Prior, me, owner_alive
from ablate.sweep.plan import Refuse, Resume, Reuse, Skip, Train, plan_job
from ablate.tracking import TrackingConfig, end_orphans, job_run, open_store, prior_run, start_parent

CODE = "c0de"
DONE = Finished("done", CODE)


def prior(status="RUNNING", chash="h", parent="p", alive=False, code=CODE):
    return Prior("r1", status, chash, parent, alive, code)


@pytest.mark.parametrize("args, want", [
    (("h", "p", False, None, None), Train()),
    (("h", "p", False, None, DONE), Reuse("done")),
    (("h", "p", True, None, DONE), Train()),
    (("h", "p", False, prior(), DONE), Resume("r1")),  # a requeued job resumes its own run
    (("h", "p", True, prior(), None), Resume("r1")),  # force retrains a config, not a half-trained job
    (("h", "p", False, prior("FINISHED"), None), Skip("r1")),
    (("h", "p", False, prior("FAILED"), None), Resume("r1")),
    (("h", None, False, prior(parent=None), None), Resume("r1")),  # a single run in a fixed hydra.run.dir
])
def test_the_plan(args, want):
    assert plan_job(*args, code=CODE) == want


def test_code_that_changed_under_a_run_is_a_decision_not_an_accident():
    """A killed run of other code is not resumed unless resume_any (then it is, and the job records both commits);
    a FINISHED run of other code is reused unless reuse_any is off (then the job trains anew and says why)."""
    other = prior(code="0ther")
    plan = plan_job("h", "p", False, other, None, code=CODE)
    assert isinstance(plan, Refuse) and "started by other code (digest 0ther, this is c0de)" in plan.why
    assert plan_job("h", "p", False, other, None, code=CODE, resume_any=True) == Resume("r1")
    assert isinstance(plan_job("h", "p", False, prior(code=None), None, code=CODE), Refuse)  # from before the digest
    stale = Finished("old", "0ther")
    assert plan_job("h", "p", False, None, stale, code=CODE) == Reuse("old")  # the default: reuse=any_code
    plan = plan_job("h", "p", False, None, stale, code=CODE, reuse_any=False)
    assert isinstance(plan, Train) and "computed by other code (digest 0ther)" in plan.why


@pytest.mark.parametrize("p, why", [
    (prior(chash="other"), "has another config"),
    (prior(parent="another sweep"), "belongs to another sweep"),
    (prior(alive=True), "still trained by a live process"),
    (prior("FINISHED", chash="other"), "has another config"),  # a finished run of another config is not this job's
])
def test_a_run_that_is_not_this_jobs_is_never_resumed(p, why):
    plan = plan_job("h", "p", False, p, None, code=CODE)
    assert isinstance(plan, Train) and why in plan.why
    assert plan_job("h", "p", False, p, DONE, code=CODE) == Reuse("done")


def test_owners_are_alive_while_their_process_is():
    assert owner_alive(me(), None, 60.0)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    host = os.uname().nodename
    with open(f"/proc/{child.pid}/stat") as f:
        start = f.read().rsplit(")", 1)[1].split()[19]
    owner = f"{host}:{child.pid}:{start}"
    assert owner_alive(owner, None, 60.0)
    child.kill()
    child.wait()
    assert not owner_alive(owner, None, 60.0)
    assert not owner_alive(f"{host}:{os.getpid()}:1", None, 60.0)  # the same pid, another start: a reused number
    now = time.time()
    assert owner_alive("node7:12:34", now - 10, 60.0, now) and not owner_alive("node7:12:34", now - 100, 60.0, now)


@pytest.mark.slow
def test_a_killed_sweeps_runs_end_killed_and_live_ones_stay(tmp_path):
    cfg = TrackingConfig(root=str(tmp_path / "runs"))
    store = open_store(cfg)
    code = ("import os, sys; from ablate.tracking import TrackingConfig, open_store, start_parent, job_run; "
            f"s = open_store(TrackingConfig(root={cfg.root!r})); p = start_parent(s, 'killed', {{}}); "
            "cm = job_run(s, 'A-seed0', {'ablate.config_hash': 'h'}, p); run = cm.__enter__(); "
            "print(p, run.run_id, flush=True); os.kill(os.getpid(), 9)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == -9, res.stderr[-2000:]
    dead_parent, dead_child = res.stdout.split()
    live_parent = start_parent(store, "live", {})
    with job_run(store, "B-seed0", {"ablate.config_hash": "h2"}, live_parent) as live:
        ended = dict(end_orphans(store, cfg.stale_after_s))
        assert set(ended) == {dead_parent, dead_child}
        assert store.client.get_run(live.run_id).info.status == "RUNNING"
    for rid in (dead_parent, dead_child):
        r = store.client.get_run(rid)
        assert r.info.status == "KILLED" and "orphaned: its owner" in r.data.tags["ablate.error"]
    assert prior_run(store, dead_child, cfg.stale_after_s).owner_alive is False


def test_a_run_that_finished_after_the_orphan_search_stays_finished(tmp_path, monkeypatch):
    """The search for RUNNING runs is a snapshot: a run that ends FINISHED (and whose process exits) before its
    owner is checked must not be turned KILLED - with four sweeps on one store that lost a finished run."""
    store = open_store(TrackingConfig(root=str(tmp_path / "runs")))
    host = os.uname().nodename
    run = store.client.create_run(store.experiment_id, run_name="A-seed0",
                                  tags={"ablate.owner": f"{host}:999999:1", "ablate.heartbeat": f"{time.time():.0f}"})
    stale = store.client.search_runs([store.experiment_id], "attributes.status = 'RUNNING'")  # it is RUNNING here
    assert [r.info.run_id for r in stale] == [run.info.run_id]
    store.client.set_terminated(run.info.run_id, "FINISHED")  # ... and ends before the owner check
    monkeypatch.setattr(store.client, "search_runs", lambda *a, **k: stale)
    assert end_orphans(store, 3600.0) == []
    assert store.client.get_run(run.info.run_id).info.status == "FINISHED"


@pytest.mark.slow
def test_the_config_hash_is_what_a_run_computes_not_where_it_writes():
    """Moving the store or the data cache, or building the cache with other workers, keeps a config's hash (a
    sweep rerun elsewhere reuses its finished runs); any setting of what is computed changes it, nested ones too."""
    from dataclasses import asdict

    from ablate.config import load
    from ablate.identity import config_hash

    def h(*overrides):
        return config_hash(asdict(load(["variant=A", *overrides])))

    base = h()
    assert h("tracking.root=/elsewhere/store", "data.root=/elsewhere/cache", "data.workers=7") == base
    for changed in ("data.train.n=7", "data.past_dropout=0.5", "seed=1", "variant=F", "trainer.steps=5"):
        assert h(changed) != base, changed
