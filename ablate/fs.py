"""Small filesystem helpers shared by the cache and the tracking store."""

from __future__ import annotations

import os
from pathlib import Path


def ensure_writable(root: Path) -> None:
    """Create `root` if needed and prove a file can be written there (raises the OSError if not)."""
    root.mkdir(parents=True, exist_ok=True)
    probe = root / f".write-test-{os.getpid()}"
    probe.touch()
    probe.unlink()
