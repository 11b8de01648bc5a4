"""On-disk dataset caches: uint8 arrays (.npy, read memory-mapped) plus a manifest with checksums.

A cache is keyed by a hash of the world and raster configs, the split's seed range and
DATA_VERSION. It is built in a temporary folder beside its final place and renamed into place
only when complete, so an interrupted build leaves no half cache. A cache whose files no
longer match their manifest is reported in one line and rebuilt.

A full disk is an error, never a signal: the build checks the free space it needs first (its size is known),
reserves every file's blocks (posix_fallocate) and writes samples through the file (os.pwrite), not through a
memory map, whose page faults on a full filesystem would kill the process with SIGBUS. A worker that dies fails
the build in one line (a process pool that notices: concurrent.futures), and every failure removes the temporary
folder.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import io
import json
import logging
import multiprocessing as mp
import os
import shutil
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ablate.data.config import SAMPLE_KINDS, DataConfig, SplitConfig
from ablate.fs import FULL, ensure_writable, locked
from ablate.raster import RasterConfig, Renderer, channel_names, target_names
from ablate.raster.render import to_ego_frame
from ablate.world import CAUSE_KINDS, Scene, WorldConfig, episode, generate
from ablate.world.scene import MAX_EPISODE_S

DATA_VERSION = 1  # bump when the cache's layout changes


def code_digest(*more: str) -> str:
    """A hash of the code that decides what a sample renders to (the world, the rasterizer, this module, and the
    packages `more` names: a log reader's), so that editing it invalidates old caches instead of silently serving
    stale samples."""
    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = [p for d in ("world", "raster", *more) for p in (pkg / d).glob("*.py")]
    for path in sorted([*files, Path(__file__).resolve()]):
        h.update(path.name.encode() + path.read_bytes())
    return h.hexdigest()[:12]


CODE_DIGEST = code_digest()
MAX_OBJECTS = 32  # objects_future keeps the nearest this many agents
log = logging.getLogger("ablate.data")


def array_specs(world: WorldConfig, raster: RasterConfig) -> dict[str, tuple[tuple[int, ...], str]]:
    """Per-sample shape and dtype of every array in a cache."""
    n, P, K = raster.size_px, world.past_frames, world.future_steps
    return {
        "inputs": ((len(channel_names(P)), n, n), "u1"),
        "targets": ((len(target_names(K)), n, n), "u1"),
        "ego_past": ((P, 4), "f4"),
        "ego_future": ((K, 4), "f4"),
        "objects_future": ((MAX_OBJECTS, K, 5), "f4"),
        "objects_valid": ((MAX_OBJECTS,), "u1"),
        "kind": ((), "i1"),
        "cause_kinds": ((len(CAUSE_KINDS),), "u1"),
        "seed": ((), "i8"),
    }


def cache_key(world: WorldConfig, raster: RasterConfig, split: SplitConfig) -> str:
    blob = json.dumps({"world": dataclasses.asdict(world), "raster": dataclasses.asdict(raster),
                       "seeds": [split.seed_start, split.n], "departures": split.departures, "version": DATA_VERSION, "code": CODE_DIGEST}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


REST_MPS = 0.3  # at rest: every past frame slower than this
SET_OFF_M = 1.0  # set off: this far along the route by the plan's last step
DEPARTURE_STREAM = 0xD3  # the random stream, beside the seed's world, that picks a seed's departure


def sample_record(seed: int, world: WorldConfig, raster: RasterConfig,
                  departures: float = 0.0) -> tuple[dict[str, np.ndarray | int], dict]:
    """Everything a cache stores about one seed: arrays and a JSON-able description."""
    return scene_record(sample_scene(seed, world, departures), raster)


def sample_scene(seed: int, world: WorldConfig, departures: float = 0.0) -> Scene:
    """A seed's sample: its scene at t = 0; or, with probability `departures`, its expert's episode where the
    expert sets off from rest (at rest over its whole past, on by SET_OFF_M at its plan's end), where it does.

    A sample at t = 0 almost never shows a stopped expert going on (benchmarks/stopped.py: 1 of 70 waiting at red
    lights), so a policy that has stopped learns to stay; mining the episode for those moments adds them, as a driving
    log's every frame would."""
    if departures > 0.0:
        rng = np.random.default_rng([seed, DEPARTURE_STREAM])
        if rng.random() < departures:
            ep = episode(seed, world, MAX_EPISODE_S)
            frames = departure_frames(ep)
            return ep.at(int(rng.choice(frames)) if frames else ep.sim.now)  # at t = 0, the seed's own sample
    return generate(seed, world)


def departure_frames(scene: Scene) -> list[int]:
    """The frames of a scene's episode at which its expert sets off from rest."""
    v, s = scene.sim.tracks[0, :, 3], scene.sim.ego_s
    past, k = scene.cfg.past_frames, scene.cfg.future_steps
    return [i for i in scene.frames if v[i - past + 1 : i + 1].max() < REST_MPS and s[i + k] - s[i] > SET_OFF_M]


def scene_record(scene, raster: RasterConfig) -> tuple[dict[str, np.ndarray | int], dict]:
    """A sample of one scene at its frame (a seed's, or a state a policy drove into: ablate/drive/recovery.py)."""
    seed = scene.seed
    r = Renderer(scene, raster).render()
    pose = scene.ego_pose
    obj = r.objects_future
    order = np.argsort(np.linalg.norm(obj[:, 0, :2], axis=1))[:MAX_OBJECTS]
    objects = np.zeros((MAX_OBJECTS,) + obj.shape[1:], np.float32)
    objects[: len(order)] = obj[order]
    valid = np.zeros(MAX_OBJECTS, np.uint8)
    valid[: len(order)] = 1
    causes = scene.causes
    kinds = np.zeros(len(CAUSE_KINDS), np.uint8)
    for c in causes:
        kinds[CAUSE_KINDS.index(c.kind)] = 1
    arrays: dict[str, np.ndarray | int] = {"inputs": r.inputs, "targets": r.targets, "ego_past": r.ego_past, "ego_future": r.ego_future,
              "objects_future": objects, "objects_valid": valid, "kind": SAMPLE_KINDS.index(scene.kind),
              "cause_kinds": kinds, "seed": seed}
    meta = {"seed": seed, "kind": scene.kind, "mode": scene.mode, "t_s": round(scene.time_s, 3),
            "causes": [{"kind": c.kind, "object_id": c.object_id,
                        "polygons_ego_m": [np.round(to_ego_frame(pose, np.c_[p, np.zeros(len(p))])[:, :2], 3).tolist()
                                           for p in c.polygons]} for c in causes]}
    return arrays, meta


def _data_offset(path: Path) -> int:
    """Where the array's bytes start in a .npy file (after its header)."""
    with open(path, "rb") as f:
        np.lib.format.read_magic(f)
        np.lib.format.read_array_header_1_0(f)
        return f.tell()


def _build_chunk(args: tuple) -> list[dict]:
    folder, world, raster, seeds, offset, departures = args
    import cv2

    cv2.setNumThreads(1)  # one process per core
    specs = array_specs(world, raster)
    files = {name: os.open(Path(folder) / f"{name}.npy", os.O_WRONLY) for name in specs}
    try:
        starts = {name: _data_offset(Path(folder) / f"{name}.npy") for name in specs}
        metas = []
        for k, seed in enumerate(seeds):
            arrays, meta = sample_record(seed, world, raster, departures)
            for name, value in arrays.items():
                shape, dtype = specs[name]
                row = np.ascontiguousarray(np.asarray(value, dtype=dtype).reshape(shape))
                os.pwrite(files[name], row.tobytes(), starts[name] + (offset + k) * row.nbytes)  # ENOSPC, not SIGBUS
            metas.append(meta)
        for fd in files.values():
            os.fsync(fd)
        return metas
    finally:
        for fd in files.values():
            os.close(fd)


def cache_bytes(world: WorldConfig, raster: RasterConfig, n: int) -> int:
    """The bytes a cache of n samples takes: its arrays, and a generous bound for its metadata and headers."""
    arrays = sum(int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize for shape, dtype in
                 array_specs(world, raster).values())
    return n * (arrays + 4096) + (1 << 20)


def check_space(root: Path, need: int, what: str) -> None:
    """Refuse a build that cannot fit, before it starts."""
    free = shutil.disk_usage(root).free
    if free < need:
        raise OSError(f"the dataset cache ({what}) needs {need / 2**20:.0f} MiB under {root}, "
                                    f"{free / 2**20:.0f} MiB are free; free space there or set data.root elsewhere")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 22):
            h.update(chunk)
    return h.hexdigest()


def _stat(path: Path) -> list[int]:
    st = path.stat()
    return [st.st_size, st.st_mtime_ns]


def check(folder: Path, key: str, full: bool = False) -> str | None:
    """None if the cache at `folder` is complete and intact, else why not.

    Sizes and modification times are compared first and a file whose stat changed is checksummed;
    `full=True` checksums every file."""
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
    except FileNotFoundError:
        return "no manifest"
    except (OSError, ValueError) as err:
        return f"unreadable manifest ({err.__class__.__name__})"
    if manifest.get("version") != DATA_VERSION or manifest.get("key") != key:
        return f"made by data version {manifest.get('version')} with key {manifest.get('key')}"
    for name, rec in manifest.get("files", {}).items():
        path = folder / name
        if not path.is_file():
            return f"{name} is missing"
        if _stat(path) == rec["stat"] and not full:
            continue
        if path.stat().st_size != rec["stat"][0]:
            return f"{name} has {path.stat().st_size} bytes, the manifest says {rec['stat'][0]}"
        if _sha256(path) != rec["sha256"]:
            return f"{name} does not match its checksum"
    return None if manifest.get("files") else "empty manifest"


def _clean_stale(root: Path, prefix: str) -> None:
    for tmp in root.glob(f".{prefix}.tmp-*"):
        try:
            pid = int(tmp.name.rsplit("-", 2)[-2])
            os.kill(pid, 0)  # still building
        except (ValueError, ProcessLookupError):
            shutil.rmtree(tmp, ignore_errors=True)
        except PermissionError:
            pass


def build(world: WorldConfig, raster: RasterConfig, split: SplitConfig, root: Path | str, name: str = "train",
          workers: int = 0, progress: bool = True) -> Path:
    """The cache folder of `split`, built (in parallel over `workers` processes, 0 = every core) if needed."""
    raster.check_horizon(world.speed_limit_mps[1], world.horizon_s)

    def write(tmp: Path) -> dict:
        _write(tmp, world, raster, split, workers, progress, name)
        return {"n": split.n, "seed_start": split.seed_start, "world": dataclasses.asdict(world),
                "raster": dataclasses.asdict(raster)}

    return cached(root, name, cache_key(world, raster, split), write)


def cached(root: Path | str, name: str, key: str, write: Callable[[Path], dict]) -> Path:
    """The cache folder `<root>/<name>-<key>`: as it is where it is complete and intact, else built by `write` (which
    fills the temporary folder it is given and returns the manifest's description of it, `n` included) under the
    root's lock, in a temporary folder renamed into place only once complete."""
    root = Path(root).absolute()
    final = root / f"{name}-{key}"
    if final.exists() and check(final, key) is None:
        return final
    _writable(root)
    with locked(root):  # parallel jobs wanting a cache: one builds, the others wait and then hit
        return _build_locked(root, name, key, final, write)


def _writable(root: Path) -> None:
    try:
        ensure_writable(root)
    except OSError as err:
        raise OSError(f"cannot write the dataset cache under {root} ({err.strerror}); set data.root to a writable folder") from None


def _build_locked(root: Path, name: str, key: str, final: Path, write: Callable[[Path], dict]) -> Path:
    why = check(final, key) if final.exists() else "missing"
    if why is None:
        return final
    if final.exists():
        log.warning("dataset cache %s is damaged (%s); rebuilding it", final, why)
        shutil.rmtree(final)
    _clean_stale(root, f"{name}-{key}")
    tmp = root / f".{name}-{key}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    t0 = time.perf_counter()
    try:
        info = write(tmp)
        _finish(tmp, key, info, time.perf_counter() - t0)
        try:
            os.rename(tmp, final)
        except OSError:  # another process finished the same cache first
            if check(final, key) is not None:
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        if err.errno not in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
            raise
        raise OSError(f"cannot write the dataset cache under {root} ({err.strerror}); {FULL}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def _write(tmp: Path, world: WorldConfig, raster: RasterConfig, split: SplitConfig, workers: int,
           progress: bool, name: str) -> None:
    n = split.n
    check_space(tmp.parent, cache_bytes(world, raster, n), f"{name}, {n} samples")
    tmp.mkdir(parents=True)
    for arr, (shape, dtype) in array_specs(world, raster).items():
        path = tmp / f"{arr}.npy"
        with open(path, "wb") as f:  # the header, then every block of the array reserved: a full disk fails here
            np.lib.format.write_array_header_1_0(f, {"descr": np.dtype(dtype).str, "fortran_order": False,
                                                     "shape": (n,) + shape})
            size = f.tell() + n * int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
            f.flush()
            _reserve(f.fileno(), size)
    workers = workers or os.cpu_count() or 1
    seeds = list(split.seeds)
    size = max(1, min(64, n // (workers * 4) or 1))
    chunks = [(str(tmp), world, raster, seeds[i : i + size], i, split.departures) for i in range(0, n, size)]
    metas: list[dict] = []
    bar = tqdm(total=n, desc=f"building {name} ({n} samples, {workers} proc)", unit="sample", disable=not progress,
               leave=False)
    if workers == 1:
        for c in chunks:
            metas += _build_chunk(c)
            bar.update(len(c[3]))
    else:
        metas = _in_pool(chunks, workers, bar)
    bar.close()
    write_meta(tmp, metas)


def write_meta(tmp: Path, metas: list[dict]) -> None:
    with open(tmp / "meta.jsonl", "w") as f:
        for m in metas:
            f.write(json.dumps(m) + "\n")


def npy_header(shape: tuple[int, ...], dtype: str, length: int = 0) -> bytes:
    """numpy's .npy (version 1.0) header for an array of `shape`, padded with spaces to `length` bytes where given (a
    header written before the number of rows is known, and rewritten in place once it is)."""
    f = io.BytesIO()
    np.lib.format.write_array_header_1_0(f, {"descr": np.dtype(dtype).str, "fortran_order": False, "shape": tuple(shape)})
    out = f.getvalue()
    if not length:
        return out
    text = out[10:].rstrip(b" \n")
    if 10 + len(text) + 1 > length:
        raise ValueError(f"a .npy header for shape {shape} needs {10 + len(text) + 1} bytes, more than the {length} reserved")
    body = text + b" " * (length - 10 - len(text) - 1) + b"\n"
    return out[:8] + len(body).to_bytes(2, "little") + body


def _reserve(fd: int, size: int) -> None:
    """Allocate the file's blocks now (ENOSPC here, not a signal later); where the filesystem cannot, set its size."""
    try:
        os.posix_fallocate(fd, 0, size)
    except OSError as err:
        if err.errno not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            raise
        os.ftruncate(fd, size)


def _in_pool(chunks: list[tuple], workers: int, bar) -> list[dict]:
    """The chunks over `workers` spawned processes, in order. A worker that dies fails the build in one line
    instead of hanging it; an interrupt (Ctrl-C, SIGTERM) stops the workers at once."""
    metas: list[dict] = []
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))
    try:
        for out in pool.map(_build_chunk, chunks):
            metas += out
            bar.update(len(out))
    except BrokenProcessPool:
        raise OSError(WORKER_DIED) from None
    finally:
        stop_pool(pool)
    return metas


WORKER_DIED = ("a process building the dataset cache died (killed, or out of memory); run the same command again, "
               "with data.workers=1 to see its error")


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a build's pool at once, whether it finished or not: no chunk is waited for that nobody will read."""
    procs = list(getattr(pool, "_processes", {}).values())
    for proc in procs:
        proc.kill()
    for proc in procs:
        proc.join()
    # a worker killed while it sent its chunk leaves half a message in the result pipe, and the pool's manager thread
    # would wait for the rest forever: with this process's end of the pipe closed too, that read ends (EOF), which the
    # manager takes for a broken pool and stops
    pool._result_queue._writer.close()  # type: ignore[attr-defined]
    # a chunk still being fed to a killed worker would block this process's exit on the full pipe
    pool._call_queue.cancel_join_thread()  # type: ignore[attr-defined]
    pool.shutdown(wait=True, cancel_futures=True)


def _finish(tmp: Path, key: str, info: dict, seconds: float) -> None:
    files = {p.name: {"sha256": _sha256(p), "stat": _stat(p)} for p in sorted(tmp.iterdir())}
    manifest = {"version": DATA_VERSION, "code": CODE_DIGEST, "key": key, "n": info["n"], "seed_start": info.get("seed_start"),
                "build_seconds": round(seconds, 2), **{k: v for k, v in info.items() if k not in ("n", "seed_start")},
                "files": files}
    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1))


def split_world(world: WorldConfig, data: DataConfig, split: str) -> WorldConfig:
    """The world a split is drawn from: perturbed starts only in training (ChauffeurNet), as data.perturb_train says."""
    prob = data.perturb_train if split == "train" else 0.0
    return dataclasses.replace(world, perturb=dataclasses.replace(world.perturb, prob=prob))
