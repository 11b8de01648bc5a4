"""Expert-labelled recovery data (DAgger), a recipe lever (`data.recovery`, conf/recipe/dagger.yaml).

A driving log can only show where the expert went; our world's expert can say what it would do from any state.
At each round's step (`RecoveryConfig.round_steps`) the policy being trained drives `scenes` training scenes
closed loop (the next ones each round); every `record_every` steps the state it drove into is copied, the expert
drives the copy on for the plan's horizon (its own rules, the same causes), and that scene, at the visited frame,
is rendered into a sample exactly as the cache renders a seed's (`data.cache.scene_record`). The round's samples
are written to `<data.root>/recovery/<owner>/round-<r>/` in the cache's layout, with their provenance (round,
policy run, scene seed, step), whole or not at all; a resumed run reads the rounds it already has. From then on
`share` of every training batch is drawn from the recovery samples.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from ablate.data.config import RecoveryConfig
from ablate.data.dataset import DrivingDataset
from ablate.drive.config import TRACK_STEP
from ablate.drive.rollout import Drive, ModelPolicy, Policy, expert_ahead, run
from ablate.world.config import WorldConfig
from ablate.world.scenarios import build_spec
from ablate.world.scene import Scene

log = logging.getLogger("ablate.drive")


def label(drive: Drive, raster) -> tuple[dict, dict] | None:
    """The sample of the state `drive` is in now, labelled with the expert's plan from there: a copy of the drive
    driven on by the expert for the plan's horizon. None where the horizon would run past the drive's end."""
    from ablate.data.cache import scene_record

    k, K = drive.step, drive.cfg.future_steps
    if k + K > len(drive.times) - 1 or drive.end is not None:
        return None
    ahead = expert_ahead(drive, K)
    return scene_record(Scene(ahead.spec, ahead.cfg, ahead.result, k, 0.0), raster)


def collect(policy: Policy, world: WorldConfig, raster, seeds: list[int], cfg: RecoveryConfig,
            batch: int = 32, track_step: int = TRACK_STEP) -> tuple[dict[str, np.ndarray], list[dict], list[Drive]]:
    """One round's samples: the policy drives `seeds` (training scenes, the i-th built as `cfg.kind_of(i)`), every
    `record_every` steps each live drive's state is labelled. -> (stacked arrays, one meta per sample with its scene
    seed, kind and step, the drives)."""
    from ablate.data.cache import array_specs

    specs = [build_spec(s, world, cfg.kind_of(i)) for i, s in enumerate(seeds)]
    K = world.future_steps
    horizon = cfg.horizon_s + K * world.dt_s  # room for the expert's plan from the last recorded state
    rows: list[dict] = []
    metas: list[dict] = []

    def record(drives: list[Drive], _policy) -> None:
        for d in drives:
            if (d.step - d.now) % cfg.record_every or d.end is not None or d.step - d.now > cfg.horizon_s / d.dt:
                continue
            if (got := label(d, raster)) is not None:
                arrays, meta = got
                rows.append(arrays)
                metas.append({**meta, "step": int(d.step), "t_s": round(float(d.times[d.step]), 3)})

    drives = run(specs, world, policy, horizon, track_step, batch=batch, on_step=record)
    shapes = array_specs(world, raster)
    stacked = {n: np.stack([np.asarray(r[n], dtype=dt).reshape(shape) for r in rows]) if rows else
               np.zeros((0,) + shape, dt) for n, (shape, dt) in shapes.items()}
    return stacked, metas, drives


def write_round(folder: Path, arrays: dict[str, np.ndarray], metas: list[dict], provenance: dict) -> Path:
    """A round's samples in the cache's layout (manifest.json, one .npy per array, meta.jsonl with provenance),
    written to a temporary folder and renamed: whole or not at all."""
    tmp = folder.with_name(folder.name + f".tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name, a in arrays.items():
        np.save(tmp / f"{name}.npy", a)
    with open(tmp / "meta.jsonl", "w") as f:
        for m in metas:
            f.write(json.dumps({**m, **provenance}) + "\n")
    (tmp / "manifest.json").write_text(json.dumps({"n": len(metas), "files": sorted(p.name for p in tmp.iterdir()),
                                                   **provenance}, indent=1))
    try:
        os.replace(tmp, folder)
    except OSError:  # another process (a rank of the same run) wrote the same round first: theirs stands
        shutil.rmtree(tmp, ignore_errors=True)
        if not (folder / "manifest.json").exists():
            raise
    return folder


class Recovery:
    """The rounds of one training run: collects a round when its step comes (or reads it, resumed), and mixes the
    samples into the batches. `owner`: the run's id (its folder under <data.root>/recovery, its provenance)."""

    def __init__(self, cfg: RecoveryConfig, world: WorldConfig, raster, train_seeds: range, steps: int, root: Path,
                 owner: str, seed: int, channels_last: bool = False, track_step: int = TRACK_STEP) -> None:
        self.cfg, self.world, self.raster, self.seeds, self.seed = cfg, world, raster, train_seeds, seed
        self.at, self.folder, self.owner, self.channels_last = cfg.round_steps(steps), Path(root) / owner, owner, channels_last
        self.rounds: list[DrivingDataset] = []
        self.track_step = track_step  # the preview the policy drives with, as in evaluation
        self.n = 0

    def _round_seeds(self, r: int) -> list[int]:
        n = len(self.seeds)
        return [self.seeds[(r * self.cfg.scenes + i) % n] for i in range(self.cfg.scenes)]

    def before_step(self, model, step: int) -> dict[str, float]:
        """Collect (or read) every round due by `step` and not yet in; -> its cost and size, to log."""
        out: dict[str, float] = {}
        while len(self.rounds) < len(self.at) and self.at[len(self.rounds)] <= step:
            r = len(self.rounds)
            folder = self.folder / f"round-{r}"
            if not (folder / "manifest.json").exists():
                t0 = time.perf_counter()
                training = model.training
                try:
                    policy = ModelPolicy(f"recovery-{r}", model, self.raster, self.channels_last)
                    arrays, metas, drives = collect(policy, self.world, self.raster, self._round_seeds(r), self.cfg,
                                                   track_step=self.track_step)
                finally:
                    model.train(training)
                write_round(folder, arrays, metas, {"round": r, "policy_run": self.owner, "at_step": step})
                seconds = time.perf_counter() - t0
                ended = sum(d.end is not None for d in drives) / max(len(drives), 1)
                out.update({"recovery/round_s": seconds, "recovery/samples": len(metas), "recovery/ended_early": ended})
                log.info("recovery round %d at step %d: %d scenes driven (%.0f%% ended early), %d states labelled by "
                         "the expert in %.0f s", r, step, len(drives), 100 * ended, len(metas), seconds)
            self.rounds.append(DrivingDataset(folder))
            self.n = sum(len(d) for d in self.rounds)
        return out

    def mix(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, torch.Tensor]:
        """The batch with its last `share` of samples replaced by recovery samples (drawn from (seed, step): a
        resumed run draws the same)."""
        size = len(batch["inputs"])
        take = min(size, int(round(self.cfg.share * size)))
        if not self.n or not take:
            return batch
        gen = torch.Generator().manual_seed(self.seed * 1_000_003 + step)
        idx = torch.randint(self.n, (take,), generator=gen).tolist()
        picked = torch.utils.data.default_collate([self._item(i) for i in idx])
        return {k: torch.cat([v[: size - take], picked[k].to(v.dtype)]) if k in picked else v for k, v in batch.items()}

    def _item(self, i: int) -> dict[str, torch.Tensor]:
        for d in self.rounds:
            if i < len(d):
                return d[i]
            i -= len(d)
        raise IndexError(i)
