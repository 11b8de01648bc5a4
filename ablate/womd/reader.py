"""Where a user's WOMD shards are (`data.womd.path`: a file, a folder or a glob) and the scenarios in them, streamed
record by record across shards; every failure is one line naming the file (and the byte offset)."""

from __future__ import annotations

import glob
from collections.abc import Iterator
from pathlib import Path

from ablate.womd.proto import parse
from ablate.womd.tfrecord import WomdError, records

SHARD_GLOB = "*.tfrecord*"  # WOMD's names: training.tfrecord-00000-of-01000, validation.tfrecord-...


def shards(spec: str | Path) -> list[Path]:
    """The shard files `spec` names, sorted: one file, every `*.tfrecord*` file of a folder, or a glob's matches."""
    text = str(spec)
    path = Path(text).expanduser()
    if path.is_file():
        return [path]
    if path.is_dir():
        found = sorted(p for p in path.glob(SHARD_GLOB) if p.is_file())
        if not found:
            raise WomdError(f"{path}: no TFRecord shards ({SHARD_GLOB}) in this folder; point data.womd.path at the "
                            "folder of WOMD's scenario shards (uncompressed/scenario/training, ...)")
        return found
    if glob.has_magic(text):
        found = sorted(Path(p) for p in glob.glob(str(path), recursive=True) if Path(p).is_file())
        if not found:
            raise WomdError(f"{text}: the glob matches no file; check data.womd.path")
        return found
    raise WomdError(f"{text}: no such file or folder; point data.womd.path at a WOMD shard, a folder of them or a glob")


def scenarios(spec: str | Path) -> Iterator[tuple[Path, int, object]]:
    """(shard, byte offset, Scenario) of every record of every shard `spec` names, one record in memory at a time."""
    for shard in shards(spec):
        for offset, data in records(shard):
            yield shard, offset, parse(data, f"{shard}: byte {offset}")
