"""Small filesystem helpers shared by the cache and the tracking store."""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Iterator


def ensure_writable(root: Path) -> None:
    """Create `root` if needed and prove a file can be written there (raises the OSError if not)."""
    root.mkdir(parents=True, exist_ok=True)
    probe = root / f".write-test-{os.getpid()}"
    probe.touch()
    probe.unlink()


@contextlib.contextmanager
def locked(folder: Path) -> Iterator[None]:
    """An exclusive lock on the folder itself, held for the block: no lock files are left behind, and a
    process that dies releases it."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)
