"""Small filesystem helpers shared by the cache and the tracking store."""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

FULL = "free space there or point data.root / tracking.root at another disk"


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


def atomic_write(path: Path, data: bytes | memoryview) -> None:
    """Write to a temporary file, then rename it over `path`: the file is whole or absent, and a failed write (a
    full disk, a file size limit) leaves the previous one intact. Raises OSError in one line, with the fix."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OSError(f"cannot write {path} ({err.strerror or err}); {FULL}; the previous file is intact") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
