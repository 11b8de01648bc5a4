"""Training engine: learning works (overfit), runs repeat exactly, bad numbers stop loudly, checkpoints load."""

import math
from pathlib import Path

import pytest
import torch

from ablate.checkpoint import load_checkpoint, save_checkpoint
from ablate.config import model_config
from ablate.data import SplitConfig, build
from ablate.data.dataset import DrivingDataset
from ablate.engine import Diverged, MemoryTracker, NonFiniteLoss, fit, seed_everything, train_step
from ablate.evaluation import evaluate
from ablate.models import build_model
from ablate.raster import RasterConfig
from ablate.recipe import LossWeights, OptimConfig, TrainerConfig
from ablate.world import WorldConfig

SMALL = ("model/feature_net=debug", "model.agent_hidden=16", "model.attention_hidden=16", "model.z_dim=16")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("cache")
    w, r = WorldConfig(), RasterConfig()
    return {s: DrivingDataset(build(w, r, SplitConfig(start, n), root, s, workers=1, progress=False))
            for s, start, n in (("train", 0, 8), ("val", 10_000, 4), ("test", 20_000, 4))}


def _batch(ds, n):
    return {k: torch.stack([ds[i][k] for i in range(n)]) for k in ds[0]}


def _model(name, seed=0):
    return build_model(model_config(name, *SMALL), RasterConfig(), WorldConfig(), seed)


@pytest.mark.slow
@pytest.mark.parametrize("name, steps, lr", [("A", 500, 1e-2), ("F", 400, 3e-3)])  # F at 1e-2: 0.96 CV at 300 steps
def test_a_small_batch_is_learnt_far_below_constant_velocity(data, name, steps, lr):
    seed_everything(0, 1)
    m = _model(name)
    batch = _batch(data["train"], 4)
    opt = torch.optim.Adam(m.parameters(), lr=lr)
    for step in range(1, steps + 1):
        train_step(m, batch, opt, LossWeights(), step)
    ev = evaluate(m, [batch], LossWeights(), 0.2)
    assert ev["ade"] < 0.5 * ev["cv_ade"], {k: ev[k] for k in ("ade", "cv_ade", "loss_waypoint", "loss_offset")}


@pytest.mark.slow
def test_the_default_recipe_drives_below_constant_velocity_on_a_few_hundred_samples(tmp_path):
    """The configured recipe (conf/: model, loss, optimiser) on the debug model learns 256 training scenes to below
    constant velocity's ADE within a bounded number of steps: a step count, not a time."""
    from ablate.config import load

    app = load(["model/feature_net=debug", "data=smoke"])
    ds = DrivingDataset(build(app.world, app.raster, SplitConfig(0, 256), tmp_path, "train", workers=1, progress=False))
    seed_everything(0, 1)
    m = build_model(app.model, app.raster, app.world)
    cfg = TrainerConfig(steps=400, batch_size=16, eval_every=10**6, threads=1, snapshot_every=0)
    fit(m, ds, [ds[0]], [ds[0]], cfg, app.optim, app.loss, MemoryTracker(), app.world.dt_s)
    loader = torch.utils.data.DataLoader(ds, batch_size=64)
    ev = evaluate(m, loader, app.loss, app.world.dt_s)
    assert ev["ade"] < ev["cv_ade"], {k: ev[k] for k in ("ade", "cv_ade", "decision_ade_ratio", "rest_ade_ratio")}


@pytest.mark.slow
def test_same_seed_same_weights(data):
    """The same seed trains to the same weights; the steps do change them; another seed starts elsewhere."""
    flat = lambda m: torch.cat([p.detach().flatten() for p in m.parameters()])

    def run(seed=3):
        seed_everything(seed, 1)
        m = _model("B", seed)
        init = flat(m).clone()
        opt = torch.optim.Adam(m.parameters(), lr=1e-3)
        for step in range(1, 4):
            train_step(m, _batch(data["train"], 4), opt, LossWeights(), step)
        return init, flat(m)

    (init, trained), (init2, trained2) = run(), run()
    assert torch.equal(init, init2) and torch.equal(trained, trained2)
    assert (trained - init).abs().max() > 1e-4  # three Adam steps moved every run's weights
    assert not torch.equal(run(seed=4)[0], init)


def test_training_without_deterministic_mode_s_nan_fill_is_bit_identical(data):
    """`seed_everything` keeps torch's deterministic algorithms but drops their NaN fill of new tensors: no op of
    the model reads a tensor before writing it, so F's steps (every component) give the same weights either way."""
    def run(fill):
        seed_everything(5, 1)
        torch.utils.deterministic.fill_uninitialized_memory = fill
        m = _model("F")
        opt = torch.optim.Adam(m.parameters(), lr=1e-3)
        for step in range(1, 4):
            train_step(m, _batch(data["train"], 4), opt, LossWeights(), step)
        return torch.cat([p.detach().flatten() for p in m.parameters()])

    seed_everything(0, 1)
    assert torch.are_deterministic_algorithms_enabled() and not torch.utils.deterministic.fill_uninitialized_memory
    try:
        assert torch.equal(run(True), run(False))
    finally:
        torch.utils.deterministic.fill_uninitialized_memory = False


def test_non_finite_loss_stops_with_a_clear_message(data):
    m = _model("A")
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    batch = _batch(data["train"], 2)
    batch["ego_future"] = batch["ego_future"].clone()
    batch["ego_future"][0, 0, 3] = float("nan")  # a NaN speed label
    with pytest.raises(NonFiniteLoss, match=r"the loss became nan at step 7 \(speed=nan\); lower optim.lr or check the data"):
        train_step(m, batch, opt, LossWeights(), 7)


def test_a_diverging_run_fails_instead_of_finishing(data, tmp_path):
    seed_everything(0, 1)
    cfg = TrainerConfig(steps=60, batch_size=4, eval_every=1000, threads=1, divergence=10.0, divergence_steps=5)
    with pytest.raises(Diverged, match=r"the loss diverged: .* above 10 x its first value .*lower optim.lr \(now 1e\+06\)"):
        fit(_model("A"), data["train"], data["val"], data["test"], cfg, OptimConfig(lr=1e6), LossWeights(), MemoryTracker(),
            0.2, tmp_path / "model.pt")
    assert not (tmp_path / "model.pt").exists()  # no checkpoint of a diverged run


@pytest.mark.slow
def test_fit_logs_validation_and_test_and_saves_a_loadable_checkpoint(data, tmp_path):
    seed_everything(0, 1)
    m = _model("F")
    tracker = MemoryTracker()
    cfg = TrainerConfig(steps=4, batch_size=4, eval_every=2, threads=1)
    final = fit(m, data["train"], data["val"], data["test"], cfg, OptimConfig(), LossWeights(), tracker, 0.2,
                tmp_path / "model.pt")
    steps_with_val = [s for s, v in tracker.history if "val/ade" in v]
    assert steps_with_val == [2, 4]
    for key in ("test/ade", "test/fde", "test/cv_ade", "test/collision_m2", "test/collision_rate", "test/offroad_rate",
                "test/entropy", "test/entropy_norm", "test/cause_mass", "test/cause_lift", "test/loss_waypoint",
                "test/road_ahead_cause_lift", "test/uniform_cause_hit", "test/cause_lift_over_baseline"):
        assert key in final and math.isfinite(final[key]), key
    lrs = [v["train/lr"] for _, v in tracker.history if "train/lr" in v]
    assert lrs == sorted(lrs, reverse=True) and lrs[0] < OptimConfig().lr  # exponential decay
    fresh = _model("F")
    load_checkpoint(fresh, tmp_path / "model.pt")
    for (k, a), b in zip(m.state_dict().items(), fresh.state_dict().values()):
        assert torch.equal(a, b), k
    assert not list(tmp_path.glob("*.tmp"))


def test_a_spent_time_budget_ends_training_then_validates_tests_and_checkpoints_at_the_step_reached(data, tmp_path):
    seed_everything(0, 1)
    tracker = MemoryTracker()
    cfg = TrainerConfig(steps=1000, batch_size=2, eval_every=500, threads=1, budget_s=1e-9,  # spent by the first step
                        snapshot_every=1)
    final = fit(_model("A"), data["train"], data["val"], data["test"], cfg, OptimConfig(), LossWeights(), tracker, 0.2,
                tmp_path / "model.pt", tmp_path / "snapshot.pt")
    assert final["train/steps"] == 1 and final["train/samples_per_s"] > 0
    assert [s for s, v in tracker.history if "train/loss" in v] == [1]
    assert [s for s, v in tracker.history if "val/ade" in v] == [1]  # validated where it stopped, not at eval_every
    assert [s for s, v in tracker.history if "test/ade" in v] == [1]
    assert (tmp_path / "model.pt").exists() and not (tmp_path / "snapshot.pt").exists()  # finished: nothing to resume


def test_averaged_weights_are_the_ones_validated_tested_and_saved(data, tmp_path):
    """trainer.average_last: the last validation (where a recipe is chosen) reads the same weights as the test."""
    seed_everything(0, 1)
    m, tracker = _model("A"), MemoryTracker()
    cfg = TrainerConfig(steps=6, batch_size=2, eval_every=3, threads=1, average_last=3)
    final = fit(m, data["train"], data["val"], data["test"], cfg, OptimConfig(), LossWeights(), tracker, 0.2,
                tmp_path / "model.pt")
    saved = _model("A")
    load_checkpoint(saved, tmp_path / "model.pt")
    val, test = (evaluate(saved, torch.utils.data.DataLoader(data[s], batch_size=2), LossWeights(), 0.2) for s in ("val", "test"))
    last_val = next(v for s, v in reversed(tracker.history) if "val/ade" in v)
    assert last_val["val/ade"] == pytest.approx(val["ade"]) and final["test/ade"] == pytest.approx(test["ade"])
    seed_everything(0, 1)
    plain = MemoryTracker()
    fit(_model("A"), data["train"], data["val"], data["test"], TrainerConfig(steps=6, batch_size=2, eval_every=3, threads=1),
        OptimConfig(), LossWeights(), plain, 0.2)
    plain_val = [v["val/ade"] for _, v in plain.history if "val/ade" in v]
    assert [v["val/ade"] for _, v in tracker.history if "val/ade" in v][0] == plain_val[0]  # step 3: not yet averaged
    assert last_val["val/ade"] != plain_val[1]  # step 6: the mean of steps 4-6, not the last step's weights


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    m = _model("A")
    save_checkpoint(m, tmp_path / "ok.pt")

    def dies_half_way(obj, f, *a, **k):  # the start of a checkpoint where it is told to write, then the disk is full
        data = b"PK\x03\x04" + bytes(100)
        open(f, "wb").write(data) if isinstance(f, (str, Path)) else f.write(data)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", dies_half_way)
    with pytest.raises(OSError):
        save_checkpoint(m, tmp_path / "ok.pt")
    fresh = _model("A")
    load_checkpoint(fresh, tmp_path / "ok.pt")  # the old checkpoint is intact
    assert all(torch.equal(a, b) for a, b in zip(m.state_dict().values(), fresh.state_dict().values()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.pt"]


def test_bad_trainer_and_optim_config():
    with pytest.raises(ValueError, match="trainer.steps must be >= 1"):
        TrainerConfig(steps=-1)
    with pytest.raises(ValueError, match=r"trainer.budget_s must be >= 0 \(0: no time budget\), got -1"):
        TrainerConfig(budget_s=-1)
    with pytest.raises(ValueError, match="trainer.budget_s stops each process on its own clock.*set trainer.budget_s=0"):
        TrainerConfig(budget_s=60, devices=2)
    with pytest.raises(ValueError, match="optim.lr must be a positive number"):
        OptimConfig(lr=0.0)
    with pytest.raises(ValueError, match="optim.lr_decay must lie in"):
        OptimConfig(lr_decay=1.5)
    with pytest.raises(ValueError, match="optim.schedule: unknown option 'cos'; valid: exp, cosine"):
        OptimConfig(schedule="cos")


def test_schedules():
    exp = OptimConfig(lr_decay=0.5, lr_decay_steps=100)
    assert [exp.factor(s, 1000) for s in (0, 100, 200)] == [1.0, 0.5, 0.25]  # the total does not matter
    cos = OptimConfig(schedule="cosine", warmup_steps=10)
    assert cos.factor(0, 100) == pytest.approx(0.1 * 0.5 * (1 + math.cos(0.0)))  # warm-up times the cosine
    assert cos.factor(50, 100) == pytest.approx(0.5)
    assert cos.factor(100, 100) == pytest.approx(0.0) and cos.factor(150, 100) == pytest.approx(0.0)


def test_bad_loss_weight():
    with pytest.raises(ValueError, match="loss.collision must be a finite weight"):
        LossWeights(collision=-1.0)


class _Stop(Exception):
    pass


class _StopAt(MemoryTracker):
    """A job killed between steps: the tracker raises when step `at` starts logging."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def log_metrics(self, values, step):
        if step == self.at:
            raise _Stop()
        super().log_metrics(values, step)


@pytest.mark.slow
def test_a_killed_fit_resumes_from_its_snapshot_to_the_same_weights(data, tmp_path):
    cfg = TrainerConfig(steps=7, batch_size=4, eval_every=100, snapshot_every=3, threads=1)
    args = (data["train"], data["val"], data["test"], cfg, OptimConfig(), LossWeights())
    seed_everything(0, 1)
    straight = _model("B")
    fit(straight, *args, MemoryTracker(), 0.2, None, tmp_path / "straight.pt")
    seed_everything(0, 1)
    killed = _model("B")
    with pytest.raises(_Stop):
        fit(killed, *args, _StopAt(5), 0.2, None, tmp_path / "snap.pt")
    assert (tmp_path / "snap.pt").exists()
    seed_everything(0, 1)
    resumed = _model("B")  # a fresh process: new weights, then the snapshot of step 3
    tracker = MemoryTracker()
    fit(resumed, *args, tracker, 0.2, None, tmp_path / "snap.pt")
    assert [s for s, v in tracker.history if "train/loss" in v] == [4, 5, 6, 7]
    for (k, a), b in zip(straight.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k


def test_a_corrupt_snapshot_is_reported_in_one_line(data, tmp_path):
    (tmp_path / "snap.pt").write_bytes(b"not a snapshot")
    cfg = TrainerConfig(steps=2, batch_size=4, eval_every=100, snapshot_every=1, threads=1)
    with pytest.raises(OSError, match=r"snapshot .*snap.pt is unreadable .*; delete it to start this job over"):
        fit(_model("A"), data["train"], data["val"], data["test"], cfg, OptimConfig(), LossWeights(), MemoryTracker(),
            0.2, None, tmp_path / "snap.pt")


def test_bf16_is_refused_on_the_cpu():
    with pytest.raises(ValueError, match="bf16 is for GPUs"):
        TrainerConfig(precision="bf16", device="cpu")
    with pytest.raises(ValueError, match="must split evenly"):
        TrainerConfig(batch_size=5, devices=2)


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: auto means cuda here")
def test_the_gpu_preset_without_a_gpu_trains_on_the_cpu_in_fp32_and_says_so(data, caplog):
    m = _model("F")  # the debug FeatureNet: channels_last crashes its backward on a CPU, so it trains contiguous
    cfg = TrainerConfig(steps=1, batch_size=4, eval_every=100, device="auto", precision="bf16", channels_last=True, threads=1)
    with caplog.at_level("WARNING", logger="ablate.engine"):
        final = fit(m, data["train"], data["val"], data["test"], cfg, OptimConfig(), LossWeights(), MemoryTracker(), 0.2)
    assert math.isfinite(final["test/ade"]) and next(m.parameters()).dtype == torch.float32
    assert "trainer.device=auto found no GPU: training on the CPU in fp32" in caplog.text
    assert "trainer.channels_last is off for this model" in caplog.text and "features.stages.0.0.skip.0" in caplog.text
    assert all(p.is_contiguous() for p in m.parameters())


def test_the_subset_metrics_are_the_per_sample_values_averaged_over_each_subset(data):
    """decision_* and rest_* (ADE, constant velocity's, each decoder's) recompute from the per-sample values."""
    seed_everything(0, 1)
    m = _model("A")
    samples: dict = {}
    ev = evaluate(m, [_batch(data["train"], 8)], LossWeights(), 0.2, samples=samples)
    dec = samples["decision"].astype(bool)
    assert dec.any() and not dec.all(), dec  # the eight scenes hold both kinds of sample
    for prefix, sel in (("decision_", dec), ("rest_", ~dec)):
        for k in ("ade", "cv_ade", "ade_centre", "ade_true_cell", "ade_soft"):
            assert math.isclose(ev[prefix + k], float(samples[k][sel].mean()), rel_tol=1e-5), prefix + k


@pytest.mark.slow  # seconds: the fast tier stays under two minutes
def test_freed_memory_is_held_for_reuse_instead_of_faulted_in_again():
    """`hold_freed_memory` (fit calls it on a CPU): buffers freed and allocated again come back from the heap, so
    touching them costs no page faults; under glibc's starting thresholds (128 KiB, set explicitly: glibc raises its
    own as it goes, which makes an untouched process's count depend on its history) each is mapped and faulted in
    afresh.
    Counted in a subprocess of its own (the allocator's settings are per process)."""
    import subprocess
    import sys

    code = """
import ctypes, resource, sys, torch
from ablate.engine import hold_freed_memory
if sys.argv[1] == "held":
    assert hold_freed_memory()
else:
    libc = ctypes.CDLL("libc.so.6")
    assert libc.mallopt(-3, 128 * 1024) and libc.mallopt(-1, 128 * 1024)  # M_MMAP_THRESHOLD, M_TRIM_THRESHOLD
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
def step():  # a step's activations: four 16 MiB buffers, touched, then freed together
    bufs = [torch.ones(4 << 20) for _ in range(4)]
    del bufs
for _ in range(3):  # warm-up: glibc's adaptive thresholds settle too
    step()
f0 = faults()
for _ in range(10):
    step()
print((faults() - f0) // 10)
"""
    per = {}
    for mode in ("default", "held"):
        out = subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-2000:]
        per[mode] = int(out.stdout.strip())
    assert per["held"] < 100 < 1000 < per["default"], per


@pytest.mark.slow
def test_fit_draws_its_batches_by_the_weights_given(data, tmp_path):
    """`draw` (data.decision_weight's per-sample weights) decides which training samples the steps see."""

    class Counted(torch.utils.data.Dataset):
        def __init__(self, ds):
            self.ds, self.seen = ds, []

        def __len__(self):
            return len(self.ds)

        def __getitem__(self, i):
            self.seen.append(i)
            return self.ds[i]

    cfg = TrainerConfig(steps=3, batch_size=4, eval_every=100, threads=1)
    for draw, want in ((None, None), (torch.tensor([1e9] + [1.0] * 7, dtype=torch.float64), {0})):
        train = Counted(data["train"])
        seed_everything(0, 1)
        fit(_model("A"), train, data["val"], data["test"], cfg, OptimConfig(), LossWeights(), MemoryTracker(), 0.2,
            draw=draw)
        assert len(train.seen) == 12
        assert set(train.seen) == want if want else len(set(train.seen)) == 8  # two epochs of a permutation: all 8
