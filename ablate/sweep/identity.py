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
NOT_IDENTITY = (*LOCATIONS, "tracking", "data.workers", "force")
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
