"""Every message of an MCAP file read back at numpy speed, for the durability check.

An hour of the yaw test is ~120 M messages; the mcap and rosbags readers take ~10-40 us per
message here (over an hour for the bag). This scan decompresses every chunk and, through the
message index that follows it, checks every message record in the chunk's data at once
(opcode, channel and log time where the index says), walks the bytes between them (schema
and channel records; any message there is counted too) and requires the records to fill the
chunk exactly. What it yields per chunk and channel are the log times of the messages found
in the data, in file order (https://mcap.dev/spec).
"""

from __future__ import annotations

import mmap
import struct
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vib_twin.errors import VibTwinError

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

MAGIC = b"\x89MCAP0\r\n"
OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_DATA_END = 0x04, 0x05, 0x06, 0x07, 0x0F
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


class ScanError(VibTwinError):
    """The file is not what its index says; the message names the file and the place."""


@dataclass
class _Chunk:
    """One chunk's records and the message indexes that follow it."""

    records: bytes  # uncompressed
    where: str
    index: list[tuple[int, NDArray[np.uint64]]] = field(default_factory=list)  # (channel, pairs)

    @property
    def data(self) -> NDArray[np.uint8]:
        return np.frombuffer(self.records, dtype=np.uint8)


def _string(buf: bytes | memoryview, at: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, at)
    return bytes(buf[at + 4 : at + 4 + n]).decode("utf-8"), at + 4 + n


def _field(
    data: NDArray[np.uint8], offsets: NDArray[np.int64], at: int, kind: str
) -> NDArray[np.uint64]:
    """The little-endian integer of type ``kind`` at ``offsets + at`` of ``data``, gathered."""
    size = np.dtype(kind).itemsize
    raw = data[(offsets + at)[:, None] + np.arange(size)]
    values: NDArray[np.uint64] = raw.copy().view(kind).reshape(-1).astype(np.uint64)
    return values


@dataclass
class FileScan:
    """Channel id -> topic, and per channel the log times found, chunk after chunk."""

    path: Path
    topics: dict[int, str] = field(default_factory=dict)

    def _channel(self, body: bytes | memoryview) -> None:
        (channel_id,) = _U16.unpack_from(body, 0)
        topic, _ = _string(body, 4)
        self.topics[channel_id] = topic

    def _walk(self, chunk: _Chunk, start: int, stop: int) -> dict[int, list[int]]:
        """Records in ``chunk.data[start:stop]`` one by one (not in the index)."""
        found: dict[int, list[int]] = {}
        buf = chunk.records
        at = start
        while at < stop:
            op = buf[at]
            (length,) = _U64.unpack_from(buf, at + 1)
            body = buf[at + 9 : at + 9 + length]
            if op == OP_CHANNEL:
                self._channel(body)
            elif op == OP_MESSAGE:
                (channel_id,) = _U16.unpack_from(body, 0)
                (log_time,) = _U64.unpack_from(body, 6)
                found.setdefault(channel_id, []).append(log_time)
            at += 9 + length
        if at != stop:
            raise ScanError(f"{chunk.where}: a record runs over byte {stop} (to {at})")
        return found

    def _check(self, chunk: _Chunk) -> Iterator[tuple[int, NDArray[np.uint64]]]:
        data, size = chunk.data, len(chunk.data)
        parts = [(c, p.reshape(-1, 2)) for c, p in chunk.index if len(p)]
        offsets = np.concatenate([p[:, 1] for _, p in parts]).astype(np.int64) if parts else None
        extra: dict[int, list[int]] = {}
        if offsets is None:
            extra = self._walk(chunk, 0, size)
        else:
            channels = np.concatenate([np.full(len(p), c, dtype=np.uint64) for c, p in parts])
            times = np.concatenate([p[:, 0] for _, p in parts])
            if offsets.min() < 0 or offsets.max() + 31 > size:
                raise ScanError(f"{chunk.where}: the message index points outside the chunk")
            ok = (
                (data[offsets] == OP_MESSAGE)
                & (_field(data, offsets, 9, "<u2") == channels)
                & (_field(data, offsets, 15, "<u8") == times)
            )
            if not bool(ok.all()):
                bad = int(offsets[~ok][0])
                raise ScanError(f"{chunk.where}: no indexed message record at byte {bad}")
            order = np.argsort(offsets, kind="stable")
            starts = offsets[order]
            ends = starts + 9 + _field(data, starts, 1, "<u8").astype(np.int64)
            gaps = np.flatnonzero(starts[1:] != ends[:-1])
            for g in gaps.tolist():  # schema and channel records between messages
                if starts[g + 1] < ends[g]:
                    raise ScanError(f"{chunk.where}: message records overlap at {ends[g]}")
                for c, t in self._walk(chunk, int(ends[g]), int(starts[g + 1])).items():
                    extra.setdefault(c, []).extend(t)
            for c, t in self._walk(chunk, 0, int(starts[0])).items():
                extra.setdefault(c, []).extend(t)
            for c, t in self._walk(chunk, int(ends[-1]), size).items():
                extra.setdefault(c, []).extend(t)
            for channel_id, pairs in parts:
                yield channel_id, pairs[np.argsort(pairs[:, 1], kind="stable"), 0]
        for channel_id, found in extra.items():
            yield channel_id, np.array(found, dtype=np.uint64)

    def chunks(self) -> Iterator[tuple[int, NDArray[np.uint64]]]:
        """(channel id, log times in file order) for every chunk, in file order."""
        with self.path.open("rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
            if m[: len(MAGIC)] != MAGIC:
                raise ScanError(f"{self.path}: not an MCAP file (no magic)")
            at, pending = len(MAGIC), None
            while at + 9 <= len(m):
                op = m[at]
                (length,) = _U64.unpack_from(m, at + 1)
                body = m[at + 9 : at + 9 + length]  # a copy: no view outlives the map
                if op == OP_CHUNK:
                    if pending is not None:
                        yield from self._check(pending)
                    pending = self._open_chunk(body, at)
                elif op == OP_MESSAGE_INDEX and pending is not None:
                    (channel_id,) = _U16.unpack_from(body, 0)
                    (n,) = _U32.unpack_from(body, 2)
                    pairs = np.frombuffer(bytes(body[6 : 6 + n]), dtype="<u8").astype(np.uint64)
                    pending.index.append((channel_id, pairs))
                elif op == OP_CHANNEL:
                    self._channel(body)
                elif op == OP_DATA_END:
                    break
                at += 9 + length
            else:
                raise ScanError(f"{self.path}: no data end record (truncated at byte {at})")
            if pending is not None:
                yield from self._check(pending)

    def _open_chunk(self, body: bytes, at: int) -> _Chunk:
        (size,) = _U64.unpack_from(body, 16)
        compression, after = _string(body, 28)
        (n,) = _U64.unpack_from(body, after)
        records = bytes(body[after + 8 : after + 8 + n])
        if compression == "zstd":
            records = zstd.decompress(records)
        elif compression:
            raise ScanError(f"{self.path}: chunk at byte {at}: compression {compression!r}")
        if len(records) != size:
            raise ScanError(f"{self.path}: chunk at byte {at}: {len(records)} bytes, not {size}")
        return _Chunk(records, f"{self.path}: chunk at byte {at}")
