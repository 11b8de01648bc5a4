"""Identity: what makes two jobs the same job (a hash of the resolved config, minus what does not change results),
the code that computed a run, the process that owns one, and what the store records of a run's identity."""

from __future__ import annotations

import copy
import hashlib
import json
import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

LOCATIONS = ("tracking.root", "tracking.uri", "data.root", "hydra.sweep.dir", "hydra.run.dir")  # where, not what
# none of these changes what a run computes: where it writes (the data cache is keyed by what it holds), the rest of
# the tracking settings, how many processes build the cache, and whether to retrain
NOT_IDENTITY = (*LOCATIONS, "tracking", "data.workers", "force", "resume", "reuse")
# the code that decides what a run computes (the world, rasters, data, model, losses, metrics, training, evaluation,
# interpretability, closed loop); not the orchestration or the reports, so that a docs or report change reuses runs
COMPUTING = ("world", "raster", "data", "nn", "models", "interpret", "drive", "losses.py", "metrics.py", "engine.py",
             "evaluation.py", "checkpoint.py", "recipe.py")
RUN_FROM = ("ablate", "conf", "pyproject.toml")  # what a run is computed from: uncommitted changes here make it dirty
PARENT_ENV = "ABLATE_PARENT_RUN_ID"
SWEPT_ENV = "ABLATE_SWEPT_KEYS"  # the keys a sweep's command line sweeps (`model/attention=atrous,local`), for its jobs


def config_hash(resolved: dict[str, Any]) -> str:
    """What a run computes, as 16 hex digits: the resolved config less NOT_IDENTITY (dotted keys reach inside)."""
    identity = copy.deepcopy(resolved)
    for key in NOT_IDENTITY:
        *parents, last = key.split(".")
        node: Any = identity
        for p in parents:
            node = node.get(p) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()[:16]


def code_digest(commit: str | None = None) -> str:
    """12 hex digits of the computing code (COMPUTING): of this checkout, or of a commit (from git; for runs from
    before the digest was tagged). "unknown" where a commit's files cannot be read."""
    root = Path(__file__).resolve().parents[1]
    pkg = root / "ablate"
    h = hashlib.sha256()
    if commit is None:
        files = sorted(p for name in COMPUTING for p in ([pkg / name] if name.endswith(".py") else (pkg / name).rglob("*.py")))
        for p in files:
            h.update(str(p.relative_to(pkg)).encode() + b"\0" + p.read_bytes())
        return h.hexdigest()[:12]
    try:
        listing = subprocess.run(["git", "-C", str(root), "ls-tree", "-r", "--name-only", commit, "ablate"],
                                 capture_output=True, text=True, timeout=10, check=True).stdout.split()
        names = sorted(n for n in listing if n.endswith(".py") and any(
            n.removeprefix("ablate/") == c or n.removeprefix("ablate/").startswith(c + "/") for c in COMPUTING))
        for n in names:
            blob = subprocess.run(["git", "-C", str(root), "show", f"{commit}:{n}"], capture_output=True, timeout=10,
                                  check=True).stdout
            h.update(n.removeprefix("ablate/").encode() + b"\0" + blob)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return h.hexdigest()[:12] if names else "unknown"


def config_key(resolved: dict[str, Any]) -> str:
    """A configuration less its seed, as 16 hex digits: the seeds of one configuration share it (a table's row, a
    claim's side)."""
    return config_hash({k: v for k, v in resolved.items() if k != "seed"})


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def git_commit(root: Path | None = None) -> str:
    """HEAD, with "-dirty" where the checkout's code, configuration or dependencies (RUN_FROM) differ from it; a
    study's own bundle or a document written into the checkout leaves its later runs clean."""
    try:
        root = root or Path(__file__).resolve().parents[1]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", *RUN_FROM],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# -- what the store records of a run's identity ------------------------------------------------------------

@dataclass(frozen=True)
class Prior:
    """The run this job's folder names, as the store has it."""

    run_id: str
    status: str  # RUNNING, FINISHED, FAILED, KILLED
    config_hash: str | None
    parent: str | None
    owner_alive: bool  # a live process (here, or with a fresh heartbeat elsewhere) owns it
    code: str | None = None  # the digest of the code that started it (ablate.code_digest; None: from before)


@dataclass(frozen=True)
class Finished:
    """A FINISHED, trained run with the job's config hash, and the digest of the code that computed it."""

    run_id: str
    code: str | None = None
    commit: str = "unknown"


# -- owners: which process trains a run, and whether it still lives ------------------------------------------

def machine(device: str = "cpu") -> str:
    """What computed a run, below the code: the CPU (its model name and the instruction set torch's kernels use),
    the GPU where the run trains on one, and torch's build, e.g. "AMD EPYC, AVX512, torch 2.13.0+cpu". The same configuration and code can round floats
    differently on another CPU, and over thousands of steps and a closed loop that shows in the metrics."""
    import platform

    import torch

    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), model)
    except OSError:
        pass
    gpu = f", {torch.cuda.get_device_name(device)}" if device.startswith("cuda") else ""
    return f"{model}, {torch.backends.cpu.get_cpu_capability()}{gpu}, torch {torch.__version__}"


def _start_ticks(pid: int) -> str | None:
    """The process's start time in clock ticks since boot (field 22 of /proc/<pid>/stat): with the pid it names
    one process, not whichever later reuses the number."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def me() -> str:
    """host:pid:start of this process."""
    return f"{os.uname().nodename}:{os.getpid()}:{_start_ticks(os.getpid())}"


def owner_alive(owner: str | None, heartbeat_s: float | None, stale_after_s: float, now: float | None = None) -> bool:
    """On this host: the owning process exists (same pid, same start). Elsewhere (a cluster node): its last
    heartbeat is younger than stale_after_s. A run with neither is not alive."""
    if owner:
        host, pid, start = (owner.split(":") + ["", "", ""])[:3]
        if host == os.uname().nodename:
            return pid.isdigit() and _start_ticks(int(pid)) == start
    if heartbeat_s is None:
        return False
    return (now if now is not None else time.time()) - heartbeat_s < stale_after_s
