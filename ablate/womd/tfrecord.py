"""TFRecord framing, read and written without TensorFlow. Each record is

    uint64 length | uint32 masked_crc32c(length) | length bytes of data | uint32 masked_crc32c(data)

little-endian, the CRC-32C masked as TensorFlow masks it. Records are streamed one at a time (a shard is never
loaded whole) and both CRCs are checked; every failure names the file and the byte offset of the record."""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

import google_crc32c

MASK_DELTA = 0xA282EAD8


class WomdError(ValueError):
    """A shard, record or scenario that cannot be read: one line naming the file (and the byte offset)."""


def masked_crc(data: bytes) -> int:
    crc = google_crc32c.value(data)
    return (((crc >> 15) | (crc << 17)) + MASK_DELTA) & 0xFFFFFFFF


def records(path: Path | str) -> Iterator[tuple[int, bytes]]:
    """(byte offset, payload) of every record of one shard, in order, each checked against both its CRCs."""
    path = Path(path)
    with open(path, "rb") as f:
        offset = 0
        while True:
            head = f.read(12)
            if not head:
                return
            if len(head) < 12:
                raise WomdError(f"{path}: byte {offset}: truncated record (a header of {len(head)} of 12 bytes); "
                                "the shard was cut short: download it again")
            length, crc = struct.unpack("<QI", head)
            if masked_crc(head[:8]) != crc:
                raise WomdError(f"{path}: byte {offset}: the record length's CRC does not match: not a TFRecord file, "
                                "or a corrupt one")
            data = f.read(length)
            foot = f.read(4)
            if len(data) < length or len(foot) < 4:
                raise WomdError(f"{path}: byte {offset}: truncated record ({len(data)} of {length} bytes); the shard "
                                "was cut short: download it again")
            if masked_crc(data) != struct.unpack("<I", foot)[0]:
                raise WomdError(f"{path}: byte {offset}: the record's CRC does not match: the shard is corrupt; "
                                "download it again")
            yield offset, data
            offset += 12 + length + 4


def write(path: Path | str, payloads: Iterable[bytes]) -> int:
    """Write payloads as one TFRecord shard (the tests' synthetic shards); -> the records written."""
    n = 0
    with open(path, "wb") as f:
        for data in payloads:
            head = struct.pack("<Q", len(data))
            f.write(head + struct.pack("<I", masked_crc(head)) + data + struct.pack("<I", masked_crc(data)))
            n += 1
    return n
