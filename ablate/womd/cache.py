"""A split of WOMD scenarios as a dataset cache: the same arrays, manifest, lock and checks as the world's
(ablate/data/cache.py), its samples converted and rendered from the split's shards (`data=womd`, docs/womd.md).

- **Which scenarios.** The split's own shards where `data.womd.<split>` names them, else `data.womd.path`'s, each
  scenario kept where the hash of its `scenario_id` falls in the split's share (test first, then validation, the
  rest training). The first `data.<split>.n` that convert, in the shards' order and each shard's.
- **Streamed.** Records are read one at a time in this process; worker processes parse, convert and render them in
  small chunks, a few chunks in flight per worker, and the rows are appended in order. The row count is known only at
  the end, so each .npy header is written padded and rewritten in place then.
- **Keyed** by the shards' names and sizes, the selection, the world and raster configs, the split's size and a
  digest of the converting code: new shards, another split or an edited converter make another cache.
- Everything a conversion dropped or repaired is counted (`Counts`) into the manifest and logged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import multiprocessing as mp
import os
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ablate.data.cache import (
    DATA_VERSION,
    WORKER_DIED,
    array_specs,
    cached,
    code_digest,
    npy_header,
    scene_record,
    stop_pool,
    write_meta,
)
from ablate.data.config import SPLITS, DataConfig, WomdConfig
from ablate.raster import RasterConfig
from ablate.womd.convert import Counts, scene_id, to_scene
from ablate.womd.proto import parse
from ablate.womd.reader import shards
from ablate.womd.tfrecord import WomdError, records
from ablate.world import WorldConfig

HEADER_BYTES = 256  # every .npy header of a WOMD cache: room for any row count
CHUNK = 8  # records per task of a worker
log = logging.getLogger("ablate.data")


CODE_DIGEST = code_digest("womd")


def share(womd: WomdConfig, split: str) -> tuple[float, float] | None:
    """The [lo, hi) of the scenario hash that `split` keeps, or None where the split reads its own shards whole."""
    if not womd.by_hash(split):
        return None
    edges = {"test": (0.0, womd.test_share), "val": (womd.test_share, womd.test_share + womd.val_share),
             "train": (womd.test_share + womd.val_share, 1.0)}
    return edges[split]


def position(scenario_id: str) -> float:
    """Where a scenario falls in [0, 1): what the hash split compares with each split's share."""
    return scene_id(scenario_id) / 2**63


def cache_key(world: WorldConfig, raster: RasterConfig, data: DataConfig, split: str, files: list[Path]) -> str:
    blob = json.dumps({"source": "womd", "shards": [[p.name, p.stat().st_size] for p in files],
                       "share": share(data.womd, split), "n": getattr(data, split).n, "world": dataclasses.asdict(world),
                       "raster": dataclasses.asdict(raster), "version": DATA_VERSION, "code": CODE_DIGEST}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def build(world: WorldConfig, raster: RasterConfig, data: DataConfig, split: str, root: Path | str, workers: int = 0,
          progress: bool = True) -> Path:
    """The cache folder of one split of `data.womd`'s scenarios, built if needed (over `workers` processes, 0 = every
    core). WomdError, naming the file and byte offset, for a shard that cannot be read, and nothing is kept."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
    raster.check_horizon(world.speed_limit_mps[1], world.horizon_s)
    files = shards(data.womd.shards_of(split))
    key = cache_key(world, raster, data, split, files)
    return cached(root, split, key, lambda tmp: _write(tmp, world, raster, data, split, files, workers, progress))


def _items(files: list[Path]) -> Iterator[list[tuple[str, bytes]]]:
    chunk: list[tuple[str, bytes]] = []
    for shard in files:
        for offset, data in records(shard):
            chunk.append((f"{shard}: byte {offset}", data))
            if len(chunk) == CHUNK:
                yield chunk
                chunk = []
    if chunk:
        yield chunk


def _convert(args: tuple) -> tuple[list[tuple[dict, dict]], dict[str, int], int]:
    """A chunk of records -> (the rows of the scenarios the split keeps that convert, what was dropped, how many of
    the chunk's scenarios the split keeps)."""
    items, world, raster, keep = args
    import cv2

    cv2.setNumThreads(1)  # one process per core
    specs = array_specs(world, raster)
    counts, rows, kept = Counts(), [], 0
    for where, data in items:
        s = parse(data, where)
        if keep is not None and not keep[0] <= position(s.scenario_id) < keep[1]:
            continue
        kept += 1
        scene = to_scene(s, world, counts)
        if scene is None:
            continue
        arrays, meta = scene_record(scene, raster)
        row = {name: np.ascontiguousarray(np.asarray(arrays[name], dtype=dt).reshape(shape)).tobytes()
               for name, (shape, dt) in specs.items()}
        rows.append((row, {**meta, "scenario_id": s.scenario_id, "where": where.rsplit("/", 1)[-1]}))
    return rows, dict(counts.n), kept


def _chunks(files: list[Path], world: WorldConfig, raster: RasterConfig, keep, workers: int):
    """The converted chunks, in order: in this process (workers 1), else over spawned processes with a few chunks in
    flight per worker; a worker that dies fails the build in one line; stopping early stops the workers."""
    tasks = ((items, world, raster, keep) for items in _items(files))
    if workers == 1:
        yield from map(_convert, tasks)
        return
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))
    pending: deque = deque()
    try:
        for task in tasks:
            pending.append(pool.submit(_convert, task))
            if len(pending) >= 3 * workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    except BrokenProcessPool:
        raise OSError(WORKER_DIED) from None
    finally:
        stop_pool(pool)


def _write(tmp: Path, world: WorldConfig, raster: RasterConfig, data: DataConfig, split: str, files: list[Path],
           workers: int, progress: bool) -> dict:
    n = getattr(data, split).n
    specs = array_specs(world, raster)
    tmp.mkdir(parents=True)
    out = {name: open(tmp / f"{name}.npy", "wb") for name in specs}
    counts, kept = Counts(), 0
    metas: list[dict] = []
    workers = workers or os.cpu_count() or 1
    bar = tqdm(total=n, desc=f"building {split} from WOMD (at most {n} scenarios, {workers} proc)", unit="scenario",
               disable=not progress, leave=False)
    try:
        for f in out.values():
            f.write(b"\0" * HEADER_BYTES)  # rewritten once the row count is known
        for rows, dropped, k in _chunks(files, world, raster, share(data.womd, split), workers):
            kept += k
            for reason, c in dropped.items():
                counts.add(reason, c)
            for row, meta in rows[: n - len(metas)]:
                for name, f in out.items():
                    f.write(row[name])
                metas.append(meta)
                bar.update(1)
            if len(metas) >= n:
                break
        if not metas:
            raise WomdError(f"{data.womd.shards_of(split)}: no scenario of the {split} split converts ({kept} fall in "
                            f"its share; {'; '.join(counts.lines()) or 'none dropped'}); give that split more shards "
                            f"(data.womd.{split}=...) or a larger share")
        for name, f in out.items():
            shape, dt = specs[name]
            f.seek(0)
            f.write(npy_header((len(metas), *shape), dt, HEADER_BYTES))
            f.flush()
            os.fsync(f.fileno())
    finally:
        for f in out.values():
            f.close()
        bar.close()
    write_meta(tmp, metas)
    for line in counts.lines():
        log.info("womd %s: %s", split, line)
    return {"n": len(metas), "source": "womd", "causes_known": False, "shards": [p.name for p in files],
            "share": share(data.womd, split), "counts": dict(counts.n), "world": dataclasses.asdict(world),
            "raster": dataclasses.asdict(raster)}


def scenes(world: WorldConfig, data: DataConfig, split: str, n: int, future_s: float) -> list:
    """The split's first `n` scenes that convert with `future_s` of their log after the current frame, in the
    cache's order (log replay drives them: ablate/drive/replay.py). WomdError where none does."""
    keep, counts, out = share(data.womd, split), Counts(), []
    for shard in shards(data.womd.shards_of(split)):
        for offset, raw in records(shard):
            s = parse(raw, f"{shard}: byte {offset}")
            if keep is not None and not keep[0] <= position(s.scenario_id) < keep[1]:
                continue
            scene = to_scene(s, world, counts, future_s)
            if scene is not None:
                out.append(scene)
                if len(out) == n:
                    return out
    if not out:
        raise WomdError(f"{data.womd.shards_of(split)}: no scenario of the {split} split has {future_s:g} s of log "
                        f"after its current step ({'; '.join(counts.lines()) or 'none in its share'}); lower "
                        "closed_loop.horizon_s")
    return out
