"""ablate-train as a process of its own, its output read as it comes: for tests that interrupt it."""

import os
import subprocess
import sys
import threading
import time
from pathlib import Path


class Running:
    """ablate-train (or another of ablate's commands: `module`) in its own process group, its output read as it
    comes."""

    def __init__(self, tmp: Path, args: list[str], module: str = "ablate.train"):
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", module, *args], cwd=tmp, env=env, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    def wait_for(self, marker: str, timeout: float = 600) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and self.proc.poll() is None:
            if any(marker in ln for ln in self.lines):
                return True
            time.sleep(0.02)
        return any(marker in ln for ln in self.lines)

    def finish(self, timeout: float = 300) -> int:
        rc = self.proc.wait(timeout)
        self._reader.join(10)
        return rc

    @property
    def output(self) -> str:
        return "".join(self.lines)


def run(tmp: Path, args: list[str]) -> tuple[int, str]:
    r = Running(tmp, args)
    return r.finish(), r.output


def half_a_chunk(flag: str) -> None:
    """In a worker of a ProcessPoolExecutor: begin sending a result that never ends (as a worker killed while it sends
    its chunk leaves it), touch `flag`, then wait to be stopped."""
    import gc
    import struct
    from multiprocessing.queues import SimpleQueue

    results = next(o for o in gc.get_objects() if isinstance(o, SimpleQueue))
    results._writer._send(struct.pack("!i", 1 << 20) + bytes(16))  # a 1 MiB message's header and its first 16 bytes
    Path(flag).touch()
    time.sleep(3600)
