"""What makes two jobs the same job: a hash of the resolved config, minus what does not change results."""

from __future__ import annotations

import copy
import hashlib
import json
import subprocess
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
PARENT_ENV = "ABLATE_PARENT_RUN_ID"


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
    root = Path(__file__).resolve().parents[2]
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


def git_commit() -> str:
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
