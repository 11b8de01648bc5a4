"""What makes two jobs the same job: a hash of the resolved config, minus what does not change results."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any

# where results are logged, where the data cache lives (its content is keyed by what it holds), how many processes
# build it, and whether to retrain: none of them changes what a run computes
NOT_IDENTITY = ("tracking", "force", "data.root", "data.workers")
LOCATIONS = ("tracking.root", "tracking.uri", "data.root", "hydra.sweep.dir", "hydra.run.dir")  # where, not what
PARENT_ENV = "ABLATE_PARENT_RUN_ID"


def config_hash(resolved: dict[str, Any]) -> str:
    """What a run computes, as 16 hex digits: the resolved config less NOT_IDENTITY (dotted keys reach inside)."""
    identity = _without(resolved, NOT_IDENTITY)
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _without(d: dict[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    here = {k for k in keys if "." not in k}
    inner: dict[str, list[str]] = {}
    for k in keys:
        if "." in k:
            head, rest = k.split(".", 1)
            inner.setdefault(head, []).append(rest)
    return {k: _without(v, tuple(inner[k])) if k in inner and isinstance(v, dict) else v
            for k, v in d.items() if k not in here}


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
