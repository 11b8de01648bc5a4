"""Expert-labelled recovery data (DAgger, `ablate/drive/recovery.py`): a visited state labelled with the plan the
expert would make from there, written whole with its provenance, mixed into the batches; a run that trains with it."""

import json

import numpy as np
import pytest
import torch

from ablate.config import load
from ablate.data.cache import scene_record
from ablate.data.config import RecoveryConfig
from ablate.data.dataset import DrivingDataset
from ablate.drive.recovery import Recovery, collect, label, write_round
from ablate.drive.rollout import ConstantVelocity, Drive
from ablate.world import WorldConfig, episode
from ablate.world.scenarios import build_spec

WORLD = WorldConfig()
RASTER = load(["raster=smoke"]).raster  # 64 px: the smoke sweep's


def test_the_expert_s_own_states_are_labelled_exactly_as_the_cache_renders_them():
    """Driven by the expert itself, a visited state is the expert's own: its label must be the sample the cache
    renders for that seed at that frame, to the byte (the copy the expert drives on is the drive's, not a rerun)."""
    seed = 7
    d = Drive(build_spec(seed, WORLD, None), WORLD, 4.0)
    for _ in range(5):
        d.act(None)
    got, meta = label(d, RASTER)
    want, _ = scene_record(episode(seed, WORLD, 4.0).at(d.step), RASTER)
    for k in want:
        assert np.array_equal(np.asarray(got[k]), np.asarray(want[k])), k
    assert meta["seed"] == seed and d.step == d.now + 5  # the drive itself went on untouched by its copy
    assert label(Drive(build_spec(seed, WORLD, None), WORLD, 0.2), RASTER) is None  # no room for the plan's horizon


def test_a_policy_s_states_get_the_expert_s_recovery_as_their_label():
    """Constant velocity drifts off the expert's path; each state it visits is labelled with what the expert would
    do from there: a plan that starts where the policy put the ego, not the expert's logged future."""
    cfg = RecoveryConfig(rounds=1, scenes=3, horizon_s=2.0, record_every=2)
    arrays, metas, drives = collect(ConstantVelocity(), WORLD, RASTER, [3, 4, 5], cfg, batch=3)
    assert len(metas) == len(arrays["inputs"]) > 0 and {m["seed"] for m in metas} <= {3, 4, 5}
    assert all((m["step"] - drives[0].now) % 2 == 0 and m["step"] > drives[0].now for m in metas)
    first = next(i for i, m in enumerate(metas) if m["seed"] == 3)
    step = metas[first]["step"]
    d = drives[0]  # the plan's first waypoint lies one step ahead of where the policy had the ego
    ego = d.tracks[0, step]
    assert np.linalg.norm(arrays["ego_future"][first][0, :2]) == pytest.approx(ego[3] * d.dt, abs=0.6)


def test_a_round_is_written_whole_with_its_provenance_and_mixed_into_the_batches(tmp_path):
    cfg = RecoveryConfig(rounds=2, scenes=2, horizon_s=1.0, record_every=1, share=0.5, start_frac=0.5)
    assert cfg.round_steps(8) == [4, 6]
    rec = Recovery(cfg, WORLD, RASTER, range(0, 10), 8, tmp_path, "run123", seed=0)
    model = _tiny_model()
    assert rec.before_step(model, 3) == {} and rec.n == 0  # not yet
    cost = rec.before_step(model, 4)
    assert cost["recovery/samples"] == rec.n > 0 and model.training
    meta = [json.loads(ln) for ln in (tmp_path / "run123" / "round-0" / "meta.jsonl").read_text().splitlines()]
    assert {(m["round"], m["policy_run"], m["at_step"]) for m in meta} == {(0, "run123", 4)}
    assert {m["seed"] for m in meta} == {0, 1} and not list(tmp_path.glob("run123/*.tmp-*"))
    again = Recovery(cfg, WORLD, RASTER, range(0, 10), 8, tmp_path, "run123", seed=0)  # resumed: read, not driven
    assert again.before_step(model, 5) == {} and again.n == rec.n
    batch = {k: torch.stack([v] * 4) for k, v in DrivingDataset(tmp_path / "run123" / "round-0")[0].items()}
    batch["seed"] = torch.full((4,), -1)
    mixed = rec.mix(batch, 5)
    assert (mixed["seed"][:2] == -1).all() and (mixed["seed"][2:] >= 0).all()  # the last half from the round
    assert torch.equal(rec.mix(batch, 5)["seed"], mixed["seed"])  # drawn from (seed, step): a resume draws alike
    second = rec.before_step(model, 8)
    assert second and {m["seed"] for m in map(json.loads, (tmp_path / "run123" / "round-1" / "meta.jsonl").read_text()
                                                .splitlines())} == {2, 3}  # the next scenes


def test_a_round_left_half_written_is_not_read(tmp_path):
    write_round(tmp_path / "round-0", {"seed": np.arange(3)}, [{"seed": i} for i in range(3)], {"round": 0})
    assert (tmp_path / "round-0" / "manifest.json").exists() and not list(tmp_path.glob("*.tmp-*"))


def _tiny_model():
    from ablate.models import build_model

    app = load(["variant=A", "model/feature_net=debug", "raster=smoke"])
    torch.manual_seed(0)
    return build_model(app.model, app.raster, app.world).train()


def test_a_round_written_twice_keeps_the_first_and_loses_nothing(tmp_path):
    """Two ranks of one run collect the same round: the second write finds it there and leaves it whole."""
    first = write_round(tmp_path / "round-0", {"seed": np.arange(3)}, [{"seed": i} for i in range(3)], {"round": 0})
    again = write_round(tmp_path / "round-0", {"seed": np.arange(5)}, [{"seed": i} for i in range(5)], {"round": 0})
    assert first == again and len(DrivingDataset(first)) == 3 and not list(tmp_path.glob("*.tmp-*"))


def test_a_round_s_scenes_are_built_as_the_kinds_it_names_in_turn():
    """data.recovery.kinds [own, parked_cars]: every other scene a parked-cars scene, the rest their seeds' own
    kinds; a kind the world lacks is refused with the valid ones named."""
    seeds = [3, 4, 5, 6]
    own = [build_spec(s, WORLD, None).kind for s in seeds]
    assert own[1] != "parked_cars" or own[3] != "parked_cars"  # the seeds do not make it true by themselves
    cfg = RecoveryConfig(rounds=1, scenes=4, horizon_s=1.0, record_every=2, kinds=["own", "parked_cars"])
    _, metas, drives = collect(ConstantVelocity(), WORLD, RASTER, seeds, cfg, batch=4)
    assert [d.spec.kind for d in drives] == [own[0], "parked_cars", own[2], "parked_cars"]
    assert {m["kind"] for m in metas if m["seed"] == 4} == {"parked_cars"}  # the samples say the kind they were built as
    assert RecoveryConfig().kind_of(5) is None
    with pytest.raises(ValueError, match="unknown scenario kind 'parked'.*valid: own, "):
        RecoveryConfig(kinds=["parked"])
