"""ablate-train end to end on a real embedded MLflow store: configs, bad input, sweeps, skip, force, failure, report."""

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ablate.config import load
from ablate.nn import ATTENTION, POSENC
from ablate.report.table import collect
from helpers.train import TINY, children, store, train


@pytest.mark.parametrize("name", ["smoke", "ablation", "paper", "recipe", "shapes"])
def test_every_experiment_composes_and_changes_what_it_says(name):
    """Each preset composes, is a sweep, and is not the plain default: what it says it changes, it changes."""
    from omegaconf import OmegaConf

    from ablate.config import CONF_DIR

    cfg, base = load([f"experiment={name}"]), load([])
    assert cfg != base, name
    header = OmegaConf.load(CONF_DIR / "experiment" / f"{name}.yaml")
    assert OmegaConf.select(header, "hydra.mode", default=None) == "MULTIRUN" or "ablation" in str(header.get("defaults"))
    if name == "paper":
        assert cfg.raster.size_px == 400 and cfg.model.feature_net.out_channels == 128
    if name == "ablation":
        assert cfg.trainer.steps == 3000 and cfg.data.recovery.rounds == 2 and cfg.closed_loop.enabled
    if name == "recipe":  # trained as the ablation trains: the levers are chosen at the budget they are used at
        ablation = load(["experiment=ablation"])
        assert (cfg.trainer.steps, cfg.data.recovery) == (ablation.trainer.steps, ablation.data.recovery)


BAD = [
    (["variant=G"], "Could not find 'variant/G'; available options: A, B, C, D, E, F"),
    (["model/attention=global"], f"Could not find 'model/attention/global'; available options: {', '.join(sorted(ATTENTION.names()))}"),
    (["model/bottleneck=vae"], "Could not find 'model/bottleneck/vae'; available options: bottleneck, max, none"),
    (["model/posenc=learned"], f"Could not find 'model/posenc/learned'; available options: {', '.join(sorted(POSENC.names()))}"),
    (["model/perception=lstm"], "Could not find 'model/perception/lstm'; available options: none, rnn"),
    (["trainer.stepz=3"], "trainer.stepz: Key 'stepz' not in 'TrainerConfig'; did you mean 'steps'?"),
    (["varient=F"], "did you mean the config group 'variant' (variant=<option>)?"),
    (["trainer.steps=many"], "trainer.steps: Value 'many' of type 'str' could not be converted to Integer"),
    (["model/posenc=fourier"], "model.posenc encodes positions for the bottleneck's pooling"),
    (["trainer.steps=-5"], "trainer.steps must be >= 1, got -5"),
    (["tracking.uri=http://127.0.0.1:9", "tracking.timeout_s=2"], "tracking server http://127.0.0.1:9 is unreachable"),
    (["tracking.root=/proc/ablate"], "cannot write the tracking store under /proc/ablate"),
    (["data.val.seed_start=10"], "overlap data.val seeds"),
    (["-m", "variant=A,Z"], "Could not find 'variant/Z'"),
    (["interpret.panel_seed=100"], "interpret.panel_seed 100 (seeds 100..199) overlaps data.train seeds 0..255"),
    (["interpret.tile_px=0"], "interpret.tile_px must be >= 1, got 0"),
    (["variant=F", "model/feature_net=paper", "raster.size_px=100"], "stride 8 does not divide raster.size_px 100"),
    (["tracking.uri=ftp://example.org/x"], "tracking.uri 'ftp://example.org/x' has an unsupported scheme 'ftp'"),
    (["tracking.uri=sqlite:////etc/passwd"], "the tracking store /etc/passwd exists but is not an SQLite database"),
    (["hydra/launcher=fast"], "Could not find 'hydra/launcher/fast'; available options: basic, joblib, local"),
    (["seed=-1"], "seed must be >= 0, got -1"),
    (["world.expert.accel_max_mps2=0"], "world.expert.accel_max_mps2 must be > 0, got 0"),
    (["loss.perception=1e300"], "loss.perception must lie in [0, 10000], got 1e+300"),
    (["variant=B", "model.attention=global"], f"model.attention: unknown attention kind 'global'; valid: {', '.join(ATTENTION.names())}"),
    (["-m", "variant=F", "model.pooling=mean,median"], "model.pooling: unknown pooling 'median'"),
]


def _preflight(tmp: Path, args, capsys) -> tuple[int, str]:
    """ablate-train's checks before Hydra starts, in this process (the CLI runs them first: see the subprocess
    tests below for the whole command)."""
    from ablate.preflight import preflight

    flags = [a for a in args if a.startswith("-")]
    argv = [*flags, f"data.root={tmp}/cache", f"tracking.root={tmp}/runs", f"hydra.sweep.dir={tmp}/sweeps/s",
            f"hydra.run.dir={tmp}/single/s", *[a for a in args if not a.startswith("-")]]
    with pytest.raises(SystemExit) as stop:
        preflight(argv)
    return stop.value.code, capsys.readouterr().err


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_fails_before_anything_runs(tmp_path, args, message, capsys):
    code, err = _preflight(tmp_path, args, capsys)
    assert code == 2, err[-2000:]
    lines = [l for l in err.strip().splitlines() if l.startswith("ablate-train: error:")]
    assert len(lines) == 1 and message in lines[0], err[-2000:]
    assert not (tmp_path / "cache").exists() and not (tmp_path / "sweeps").exists()


def test_an_emptied_store_is_refused_not_replaced(tmp_path, capsys):
    """A 0-byte mlflow.db is a store that lost its contents: refused in one line, left as it is (a new store made of
    it would hide that every run it held is gone)."""
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "mlflow.db").write_bytes(b"")
    code, err = _preflight(tmp_path, [], capsys)
    lines = [l for l in err.strip().splitlines() if l.startswith("ablate-train: error:")]
    assert code == 2 and len(lines) == 1 and "is an empty file (0 bytes), not a new store" in lines[0], err[-2000:]
    assert (tmp_path / "runs" / "mlflow.db").stat().st_size == 0


@pytest.mark.slow
def test_bad_input_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    res = train(tmp_path, "-m", "variant=A,Z")
    assert res.returncode == 2 and res.stderr.strip().splitlines()[-1].startswith("ablate-train: error: "), res.stderr
    assert not (tmp_path / "cache").exists()


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):  # the tests that use it are slow: they train
    tmp = tmp_path_factory.mktemp("sweep")
    # the packing preset: joblib with cores // trainer.threads jobs at once
    first = train(tmp, "-m", "variant=A,F", "hydra/launcher=local", *TINY, "trainer.threads=1", sweep="first")
    return tmp, first


@pytest.mark.slow
def test_the_packing_preset_runs_jobs_in_parallel_workers_on_the_threads_asked_for(sweep):
    tmp, res = sweep
    assert res.returncode == 0, res.stderr[-3000:]
    _, _, kids = children(tmp)
    assert [r.data.params["job.threads"] for r in kids[0]] == ["1", "1"]
    pids = {r.data.tags["ablate.job.pid"] for r in kids[0]}
    from ablate.sweep.launchers import cores

    assert len(pids) == min(2, cores())  # one worker process per job where the cores allow it
    assert all(r.data.metrics["time.setup_s"] > 0 for r in kids[0])  # each job logs its fixed cost up to training
    from ablate.identity import machine

    assert {r.data.tags["ablate.job.machine"] for r in kids[0]} == {machine()}  # the CPU, its kernels, torch


@pytest.mark.slow
def test_a_packed_worker_runs_job_after_job_and_each_logs_which_it_was(tmp_path):
    # four one-thread jobs on at most two workers (joblib's processes, kept for the whole sweep)
    res = train(tmp_path, "-m", "variant=A", "seed=0,1,2,3", "hydra/launcher=local", *TINY, "trainer.threads=1",
                "hydra.launcher.n_jobs=2")
    assert res.returncode == 0, res.stderr[-3000:]
    _, _, kids = children(tmp_path)
    by_pid: dict[str, list[int]] = {}
    for r in kids[0]:
        by_pid.setdefault(r.data.tags["ablate.job.pid"], []).append(int(r.data.tags["ablate.job.in_process"]))
    assert len(kids[0]) == 4 and len(by_pid) <= 2, by_pid
    assert all(sorted(n) == list(range(1, len(n) + 1)) for n in by_pid.values()), by_pid


@pytest.mark.slow
def test_a_joblib_sweep_logs_two_finished_children_under_one_parent(sweep):
    tmp, res = sweep
    assert res.returncode == 0, res.stderr[-3000:]
    s, parents, kids = children(tmp)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert sorted(r.data.tags["ablate.variant"] for r in kids[0]) == ["A", "F"]
    for r in kids[0]:
        assert r.info.status == "FINISHED"
        for key in ("test.ade", "test.fde", "test.collision_m2", "test.collision_rate", "test.offroad_rate", "val.ade",
                    "train.loss", "test.cv_ade"):
            assert key in r.data.metrics, (r.info.run_name, key)
        assert r.data.tags["ablate.choice.model/attention"] in ("none", "atrous")
        assert r.data.params["model.attention"] in ("none", "atrous")
        arts = {a.path for a in s.client.list_artifacts(r.info.run_id)}
        assert {"config.yaml", "checkpoint", "samples"} <= arts
    f = next(r for r in kids[0] if r.data.tags["ablate.variant"] == "F")
    assert "test.entropy" in f.data.metrics and "test.cause_lift" in f.data.metrics
    assert "| A | 1 |" in res.stdout and "| F | 1 |" in res.stdout  # the report, printed
    report_files = {a.path for a in s.client.list_artifacts(parents[0].info.run_id, "report")}
    assert {"report/report.md", "report/report.csv", "report/report.tex", "report/fig6.png"} <= report_files


@pytest.mark.slow
def test_report_numbers_equal_the_logged_metrics(sweep):
    tmp, _ = sweep
    s, parents, kids = children(tmp)
    rep = collect(s, parents[0].info.run_id)
    for r in kids[0]:
        v = r.data.tags["ablate.variant"]
        for key in ("test.ade", "test.fde", "test.collision_rate"):
            assert math.isclose(rep.rows[v][key].mean, r.data.metrics[key], rel_tol=1e-9)


@pytest.mark.slow
def test_rerun_skips_finished_jobs_and_force_retrains(sweep):
    tmp, _ = sweep
    again = train(tmp, "-m", "variant=A,F", *TINY, sweep="again")
    assert again.returncode == 0, again.stderr[-3000:]
    assert (again.stdout + again.stderr).count("is FINISHED; force=true retrains") == 2
    _, _, kids = children(tmp)
    assert sorted(r.data.tags["ablate.variant"] for r in kids[1]) == ["A", "F"]  # reused, not retrained
    s = store(tmp)
    assert all("ablate.reused_run" in r.data.tags and not s.client.list_artifacts(r.info.run_id) for r in kids[1])
    assert "| A | 1 |" in again.stdout and "| F | 1 |" in again.stdout
    forced = train(tmp, "-m", "variant=A", "force=true", *TINY, sweep="forced")
    assert forced.returncode == 0, forced.stderr[-3000:]
    _, _, kids = children(tmp)
    assert [r.info.status for r in kids[2]] == ["FINISHED"]


@pytest.mark.slow
def test_a_failing_job_is_failed_with_its_traceback_and_the_sweep_goes_on(sweep):
    tmp, _ = sweep
    # a loss above 1e-9 x its first value for one step counts as diverged: that job fails at its first step
    res = train(tmp, "-m", "variant=B", "trainer.divergence=0,1e-9", "trainer.divergence_steps=1", *TINY,
                sweep="failing")
    s, parents, kids = children(tmp)
    runs = {float(r.data.params["trainer.divergence"]): r for r in kids[-1]}
    assert runs[1e-9].info.status == "FAILED" and runs[0.0].info.status == "FINISHED"
    assert "diverged" in runs[1e-9].data.tags["ablate.error"]
    assert "traceback.txt" in {a.path for a in s.client.list_artifacts(runs[1e-9].info.run_id)}
    assert "unfinished runs" in res.stdout and "FAILED" in res.stdout
    assert parents[-1].info.status == "FAILED"
    assert res.returncode == 1 and "1 job(s) of the sweep did not finish" in res.stderr, res.stderr[-2000:]


@pytest.mark.slow
def test_a_single_run_is_its_own_top_level_run(tmp_path):
    res = train(tmp_path, "variant=B", *TINY, sweep="one")
    assert res.returncode == 0, res.stderr[-3000:]
    s = store(tmp_path)
    runs = s.client.search_runs([s.experiment_id])
    assert len(runs) == 1 and runs[0].info.status == "FINISHED" and "mlflow.parentRunId" not in runs[0].data.tags
    inputs = {d.dataset.name: d.dataset for d in runs[0].inputs.dataset_inputs}  # the runs table's Dataset column
    assert sorted(inputs) == ["test", "train", "val"]
    for split, d in inputs.items():
        assert (tmp_path / "cache" / "data" / f"{split}-{d.digest}").is_dir() and "world seeds" in d.source


@pytest.mark.slow
def test_a_reused_job_folder_with_another_config_trains_a_new_run(tmp_path):
    """The job folder names an earlier run (mlflow_run_id); a different config in the same hydra.run.dir must not
    'resume' it: the new config trains in a run of its own and the earlier run keeps its own metrics."""
    first = train(tmp_path, "variant=A", *TINY, sweep="fixed")
    assert first.returncode == 0, first.stderr[-3000:]
    second = train(tmp_path, "variant=B", *TINY, sweep="fixed")
    assert second.returncode == 0, second.stderr[-3000:]
    assert "has another config" in second.stdout + second.stderr
    s = store(tmp_path)
    runs = {r.data.tags["ablate.variant"]: r for r in s.client.search_runs([s.experiment_id])}
    assert set(runs) == {"A", "B"} and all(r.info.status == "FINISHED" for r in runs.values())
    assert runs["B"].data.params["model.attention"] == "mlp" and runs["A"].data.params["model.attention"] == "none"
    history = s.client.get_metric_history(runs["A"].info.run_id, "train.loss")
    assert sorted(m.step for m in history) == [1, 2, 3]  # one training's steps, not two interleaved


GRAMMAR = [  # valid Hydra override grammar: the preflight reads it the way Hydra does
    (["model.feature_net.dilations=[1,2]"], ["model.feature_net.dilations=[1,2]"], []),
    (["-m", "seed=range(0,3)"], [], [["seed=0", "seed=1", "seed=2"]]),
    (["world.kinds=[cruise,curve]", "-m", "variant=A,F"], ["world.kinds=[cruise,curve]"], [["variant=A", "variant=F"]]),
    (["-m", "variant=choice(B,C)"], [], [["variant=B", "variant=C"]]),
    (["-m", "recipe=glob(ego_speed_*)"], [], [["recipe=ego_speed_none", "recipe=ego_speed_plane"]]),
]


@pytest.fixture(scope="module")
def one_store(tmp_path_factory):
    """One tracking store for the grammar cases: a fresh store's migrations cost seconds, and they test none."""
    return tmp_path_factory.mktemp("grammar") / "runs"


@pytest.mark.parametrize("args, base, swept", GRAMMAR, ids=[" ".join(a) for a, _, _ in GRAMMAR])
def test_the_preflight_reads_overrides_with_hydras_grammar_and_accepts_them(tmp_path, one_store, args, base, swept,
                                                                            capsys):
    from ablate.preflight import expand, preflight

    got_base, got_hydra, got_swept = expand(args + ["hydra/launcher=local", "hydra.sweep.dir=/tmp/x"])
    assert (got_base, got_hydra, got_swept) == (base, ["hydra/launcher=local", "hydra.sweep.dir=/tmp/x"], swept)
    preflight([f"data.root={tmp_path}/cache", f"tracking.root={one_store}", *args])  # no SystemExit
    assert not (tmp_path / "cache").exists()


def test_a_malformed_override_is_one_line_naming_the_grammar(tmp_path, capsys):
    code, err = _preflight(tmp_path, ["-m", "seed=range(0,"], capsys)
    assert code == 2 and err.count("\n") == 1 and "override grammar" in err, err


@pytest.fixture
def read_only_store(tmp_path):
    """An existing store that cannot be written, for root too: the immutable flag (chattr +i), else skip."""
    import shutil
    import sqlite3

    db = tmp_path / "runs" / "mlflow.db"
    db.parent.mkdir()
    sqlite3.connect(db).execute("create table t (x)").connection.close()
    db.chmod(0o444)
    if os.access(db, os.W_OK):  # root ignores the mode: the immutable flag binds it
        if not shutil.which("chattr") or subprocess.run(["chattr", "+i", str(db)], capture_output=True).returncode:
            pytest.skip("cannot make a file read-only for this user here (no chattr +i)")
    yield db
    if shutil.which("chattr"):
        subprocess.run(["chattr", "-i", str(db)], capture_output=True)


def test_a_read_only_store_is_one_line_before_anything_runs(tmp_path, read_only_store, capsys):
    code, err = _preflight(tmp_path, [], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert f"the tracking store {read_only_store} is read-only; make it writable" in err


@pytest.mark.slow
def test_a_single_run_that_crashes_ends_in_one_line_with_its_traceback_kept(tmp_path):
    """An unexpected exception in a single run (here a fit that divides by zero, patched in): one line on stderr
    that names it and where its traceback is, exit 1, traceback.txt in the run's folder and on the run, which ends
    FAILED."""
    import sys

    crash = ("import sys, ablate.engine as e; e.fit = lambda *a, **k: 1 / 0; from ablate.train import main; "
             f"sys.argv = ['ablate-train', *{[f'data.root={tmp_path}/cache', f'tracking.root={tmp_path}/runs', f'hydra.run.dir={tmp_path}/single/s', *TINY]!r}]; main()")
    res = subprocess.run([sys.executable, "-c", crash], capture_output=True, text=True, cwd=tmp_path, timeout=900)
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 1 and last.startswith("ablate-train: error: the run crashed: ZeroDivisionError"), res.stderr
    assert "Traceback" not in res.stderr, res.stderr[-2000:]
    assert (tmp_path / "single" / "s" / "traceback.txt").read_text().startswith("Traceback")
    s = store(tmp_path)
    (run,) = s.client.search_runs([s.experiment_id], "")
    assert run.info.status == "FAILED" and "traceback.txt" in {a.path for a in s.client.list_artifacts(run.info.run_id)}


def test_the_sweep_counts_the_jobs_that_did_not_say_they_finished(tmp_path):
    """Each job writes how it ended into its folder; a job that failed, or never got to say (killed, or refused by
    the store before any run existed), counts as unfinished whatever the store shows."""
    from ablate.sweep.callbacks import JOB_STATUS, unfinished_jobs

    for name, status in (("0", "finished"), ("1", "failed: the store refused"), ("2", None)):
        (tmp_path / name / ".hydra").mkdir(parents=True)
        if status:
            (tmp_path / name / JOB_STATUS).write_text(status + "\n")
    (tmp_path / "not-a-job").mkdir()
    (tmp_path / "1" / ".hydra" / "overrides.yaml").write_text("- variant=B\n- model/attention=atrous\n")
    assert unfinished_jobs(tmp_path) == ["1 (variant=B model/attention=atrous): failed: the store refused", "2: no status"]
    assert unfinished_jobs(None) == [] and unfinished_jobs(tmp_path / "missing") == []


@pytest.mark.slow
def test_resuming_across_a_code_change_is_refused_or_recorded(tmp_path):
    """A run killed under one version of the code is not resumed by another (one line, exit 2, the run untouched);
    with resume=any_code it is, and the run names both commits and digests. (The other version is the run's digest
    tag rewritten, as if an older checkout had started it.)"""
    import signal
    import time

    from helpers.process import Running

    args = [f"data.root={tmp_path}/cache", f"tracking.root={tmp_path}/runs", f"hydra.run.dir={tmp_path}/run", *TINY,
            "trainer.steps=300", "trainer.snapshot_every=5"]
    first = Running(tmp_path, args)
    deadline = time.monotonic() + 600
    while not (tmp_path / "run" / "snapshot.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    os.killpg(first.proc.pid, signal.SIGKILL)
    first.finish()
    s = store(tmp_path)
    (run,) = s.client.search_runs([s.experiment_id], "")
    s.client.set_tag(run.info.run_id, "ablate.code_digest", "0ldc0de")
    res = train(tmp_path, *args[3:], f"hydra.run.dir={tmp_path}/run")
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 2 and "was started by other code (digest 0ldc0de" in last and "resume=any_code" in last
    res = train(tmp_path, *args[3:], f"hydra.run.dir={tmp_path}/run", "resume=any_code")
    assert res.returncode == 0, res.stderr[-2000:]
    assert len(s.client.search_runs([s.experiment_id], "")) == 1  # the same run, resumed
    tags = s.client.get_run(run.info.run_id).data.tags
    assert tags["ablate.code_digest"].startswith("0ldc0de+") and "+" in tags["ablate.git_commit"]


@pytest.mark.slow
def test_a_single_run_says_how_far_it_is_and_ends_with_a_summary(tmp_path):
    res = train(tmp_path, *TINY, "closed_loop.enabled=false", "interpret.enabled=false")
    assert res.returncode == 0, res.stderr[-2000:]
    last = res.stdout.strip().splitlines()[-1]
    assert last.startswith("ablate-train: run ") and "FINISHED in" in last and "test ADE" in last and "make ui" in last
    log = next((tmp_path / "single" / "s").glob("*.log")).read_text()
    assert "step 1/3: loss" in log and "samples/s, ETA" in log


@pytest.mark.slow
def test_help_prints_the_examples_first():
    res = subprocess.run([sys.executable, "-m", "ablate.train", "--help"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "model/attention=atrous,local" in res.stdout.split("Hydra's own help")[0]


@pytest.mark.slow
def test_a_run_with_recovery_data_collects_its_round_and_says_what_it_cost(tmp_path):
    """data.recovery (conf/recipe/dagger.yaml): the round comes at its step, is kept under the data root with the
    run as its provenance, and its cost is logged on the run."""
    res = train(tmp_path, *TINY, "trainer.steps=4", "trainer.eval_every=4", "data.recovery.rounds=1",
                "data.recovery.scenes=2", "data.recovery.horizon_s=1", "closed_loop.enabled=false",
                "interpret.enabled=false")
    assert res.returncode == 0, res.stderr[-2000:]
    s = store(tmp_path)
    runs = s.client.search_runs([s.experiment_id], "")
    m = runs[0].data.metrics
    assert m["recovery.samples"] > 0 and m["recovery.round_s"] > 0
    manifest = (tmp_path / "cache" / "recovery" / runs[0].info.run_id / "round-0" / "manifest.json").read_text()
    assert f'"policy_run": "{runs[0].info.run_id}"' in manifest and '"at_step": 2' in manifest
