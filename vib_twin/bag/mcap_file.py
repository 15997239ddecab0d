"""One rosbag2 MCAP file written from whole blocks of message records (the batch path).

The file holds what :class:`vib_twin.bag.writer.BagWriter` (rosbags' MCAP storage) writes,
in the same records (only the header's library and where chunks end differ), in the MCAP
format (https://mcap.dev/spec, profile ``ros2``): the header; a data section of
chunks, each followed by its message indexes, schema and channel records inside the first
chunk (so a scan of the chunks alone, as ``vib-twin bag reindex`` does, finds them); the
``rosbag2`` metadata record; then the summary (schemas, channels, statistics, chunk
indexes, metadata index), its summary offsets and the footer.

Messages come either one at a time (:meth:`McapBulkWriter.write_message`) or as a
:class:`RecordBlock`: N rows of fixed-size message records, the exact bytes of the file, one
record per channel in every row. A block is cut into chunks of whole rows (~1 MiB, rosbags'
chunk size) and goes to the file as slices of the one array; the message indexes are
computed, not collected: record j of a row sits at a fixed offset from the row's start.

Every chunk carries the CRC-32 of its uncompressed records (rosbag2's MCAP writer writes
them too), so a damaged chunk that still decompresses is caught where it is read
(:mod:`vib_twin.bag.chunk_crc`).
"""

from __future__ import annotations

import struct
import sys
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import yaml
from numpy.typing import NDArray

from vib_twin import __version__
from vib_twin.bag import metadata
from vib_twin.bag.chunk_crc import records_crc
from vib_twin.bag.errors import BagError
from vib_twin.bag.writer import MCAP_MAGIC, typestore

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

PROFILE = "ros2"
LIBRARY = f"vib_twin-{__version__}"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
# libyaml when PyYAML has it: a fifth of the pure-Python emitter's time, the same text
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
CHUNK_SIZE = 1 << 20  # uncompressed bytes; rosbags closes its chunks past this size too
# a message record: opcode, record length (u64), channel id (u16), sequence (u32), log time
# (u64), publish time (u64), then the serialized message
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
MESSAGE_HEAD_SIZE = _MESSAGE_HEAD.size  # 31
LOG_TIME_OFFSET, PUBLISH_TIME_OFFSET = 15, 23  # within a message record


def message_head(channel_id: int, payload_size: int, log_time_ns: int = 0) -> bytes:
    """The bytes of a message record before its payload (publish time = log time, sequence
    0, as rosbags writes them)."""
    return _MESSAGE_HEAD.pack(
        OP_MESSAGE, MESSAGE_HEAD_SIZE - 9 + payload_size, channel_id, 0, log_time_ns, log_time_ns
    )


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    return struct.pack("<I", len(data)) + data


def _string_map(entries: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in entries.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


@dataclass(frozen=True)
class RecordBlock:
    """N rows of message records: row k holds one record per channel of ``records``, all at
    ``log_time_ns[k]``; ``data`` is (N, row size) bytes, exactly as they go to the file."""

    data: NDArray[np.uint8]
    log_time_ns: NDArray[np.int64]
    records: tuple[tuple[int, int], ...]  # (channel id, offset of its record in a row)

    def __post_init__(self) -> None:
        if self.data.ndim != 2 or self.data.shape[0] != self.log_time_ns.shape[0]:
            raise BagError(
                f"record block: data of shape {self.data.shape} for "
                f"{self.log_time_ns.shape[0]} log times; expected one row per log time"
            )


@dataclass(frozen=True)
class Channel:
    id: int
    topic: str
    msgtype: str
    schema_id: int
    type_description_hash: str


@dataclass
class _Index:
    """Where one channel's messages are in the pending chunk: log times, record offsets."""

    log_times: list[NDArray[np.uint64]] = field(default_factory=list)
    offsets: list[NDArray[np.uint64]] = field(default_factory=list)


@dataclass
class _Chunk:
    """The chunk being filled: its records (bytes and array slices, in order)."""

    pieces: list[bytes | memoryview] = field(default_factory=list)
    size: int = 0
    start_ns: int = 2**64 - 1
    end_ns: int = 0
    index: dict[int, _Index] = field(default_factory=dict)

    def add(self, piece: bytes | memoryview, start_ns: int, end_ns: int) -> None:
        self.pieces.append(piece)
        self.size += len(piece) if isinstance(piece, bytes) else piece.nbytes
        self.start_ns = min(self.start_ns, start_ns)
        self.end_ns = max(self.end_ns, end_ns)

    def add_index(
        self, channel_id: int, log_times: NDArray[np.uint64], offsets: NDArray[np.uint64]
    ) -> None:
        entry = self.index.setdefault(channel_id, _Index())
        entry.log_times.append(log_times)
        entry.offsets.append(offsets)


class McapBulkWriter:
    """Writes one MCAP file; :meth:`close` returns its description for ``metadata.yaml``."""

    def __init__(self, path: Path, compress: bool = False) -> None:
        self.path = Path(path)
        try:
            self._file: BinaryIO = self.path.open("xb")
        except OSError as exc:
            raise BagError(f"cannot create bag file {self.path}: {exc}") from None
        self.compression = "zstd" if compress else ""
        self._file.write(MCAP_MAGIC + _record(OP_HEADER, _string(PROFILE) + _string(LIBRARY)))
        self._typestore = typestore()
        self.schemas: dict[str, tuple[int, bytes]] = {}  # msgtype -> (id, schema record)
        self.channels: list[Channel] = []
        self._channel_records: list[bytes] = []
        self.counts: dict[int, int] = {}
        self._chunk = _Chunk()
        self._chunk_indexes: list[bytes] = []
        self.start_ns = 2**64 - 1
        self.end_ns = 0

    def add_channel(self, topic: str, msgtype: str) -> int:
        """A channel for ``topic`` (its schema from the ROS 2 Jazzy typestore); its id."""
        if msgtype not in self._typestore.fielddefs:
            raise BagError(
                f"topic {topic}: message type {msgtype!r} is unknown to the ROS 2 Jazzy "
                "typestore; cannot record it"
            )
        if msgtype not in self.schemas:
            text, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            encoding = "ros2idl" if text.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
            schema_id = len(self.schemas) + 1
            body = struct.pack("<H", schema_id) + _string(msgtype) + _string(encoding)
            body += struct.pack("<I", len(text.encode("utf-8"))) + text.encode("utf-8")
            record = _record(OP_SCHEMA, body)
            self.schemas[msgtype] = (schema_id, record)
            self._chunk.add(record, self._chunk.start_ns, self._chunk.end_ns)
        channel = Channel(
            len(self.channels) + 1,
            topic,
            msgtype,
            self.schemas[msgtype][0],
            self._typestore.hash_rihs01(msgtype),
        )
        body = struct.pack("<HH", channel.id, channel.schema_id) + _string(topic) + _string("cdr")
        # rosbags' (and rosbag2's) channel metadata; vib_twin's simulate offers no QoS here
        body += _string_map({"offered_qos_profiles": "[]"})
        record = _record(OP_CHANNEL, body)
        self.channels.append(channel)
        self._channel_records.append(record)
        self.counts[channel.id] = 0
        self._chunk.add(record, self._chunk.start_ns, self._chunk.end_ns)
        return channel.id

    def write_message(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        offset = self._chunk.size
        self._chunk.add(
            message_head(channel_id, len(data), log_time_ns) + data, log_time_ns, log_time_ns
        )
        self._chunk.add_index(
            channel_id, np.array([log_time_ns], np.uint64), np.array([offset], np.uint64)
        )
        self._count(channel_id, 1, log_time_ns, log_time_ns)
        if self._chunk.size >= CHUNK_SIZE:
            self._close_chunk()

    def rows_to_fill_chunk(self, row_size: int) -> int:
        """How many rows of ``row_size`` bytes complete the pending chunk (at least 1)."""
        return max(1, -(-(CHUNK_SIZE - self._chunk.size) // row_size))

    def write_block(self, block: RecordBlock) -> None:
        """Append the block's rows; its memory may be reused once this returns (rows left
        in a pending chunk are copied)."""
        n, row_size = block.data.shape
        if n and int(block.log_time_ns.min()) < 0:
            raise BagError(f"bag file {self.path}: negative log time in a record block")
        flat = block.data.reshape(-1)  # rows are contiguous: a chunk is a slice of them
        times = block.log_time_ns.astype(np.uint64)  # a copy: the index keeps it
        first = 0
        while first < n:
            take = min(n - first, self.rows_to_fill_chunk(row_size))
            rows = slice(first, first + take)
            base = self._chunk.size
            chunk_times = times[rows]
            start, end = int(chunk_times.min()), int(chunk_times.max())
            self._chunk.add(flat[first * row_size : (first + take) * row_size].data, start, end)
            steps = np.arange(take, dtype=np.uint64) * np.uint64(row_size)
            for channel_id, offset in block.records:
                self._chunk.add_index(channel_id, chunk_times, steps + np.uint64(base + offset))
                self._count(channel_id, take, start, end)
            first += take
            if self._chunk.size >= CHUNK_SIZE:
                self._close_chunk()
        if n and self._chunk.pieces and not isinstance(self._chunk.pieces[-1], bytes):
            self._chunk.pieces[-1] = bytes(self._chunk.pieces[-1])

    def _count(self, channel_id: int, n: int, start_ns: int, end_ns: int) -> None:
        self.counts[channel_id] += n
        self.start_ns = min(self.start_ns, start_ns)
        self.end_ns = max(self.end_ns, end_ns)

    def _close_chunk(self) -> None:
        chunk, self._chunk = self._chunk, _Chunk()
        if not chunk.pieces:
            return
        if not chunk.index:  # schemas and channels only: no times to state
            chunk.start_ns = chunk.end_ns = 0
        crc = records_crc(chunk.pieces)
        if self.compression:
            stored: list[bytes | memoryview] = [zstd.compress(b"".join(chunk.pieces))]
        else:
            stored = chunk.pieces
        stored_size = sum(len(p) if isinstance(p, bytes) else p.nbytes for p in stored)
        head = struct.pack("<QQQI", chunk.start_ns, chunk.end_ns, chunk.size, crc)
        head += _string(self.compression) + struct.pack("<Q", stored_size)
        chunk_start = self._file.tell()
        self._file.write(struct.pack("<BQ", OP_CHUNK, len(head) + stored_size) + head)
        for piece in stored:
            self._file.write(piece)
        chunk_end = self._file.tell()
        index_offsets = []
        for channel_id in sorted(chunk.index):
            entry = chunk.index[channel_id]
            pairs = np.empty((sum(t.size for t in entry.log_times), 2), dtype="<u8")
            pairs[:, 0] = np.concatenate(entry.log_times)
            pairs[:, 1] = np.concatenate(entry.offsets)
            index_offsets.append((channel_id, self._file.tell()))
            body = struct.pack("<HI", channel_id, pairs.nbytes) + pairs.tobytes()
            self._file.write(_record(OP_MESSAGE_INDEX, body))
        offsets = b"".join(struct.pack("<HQ", cid, off) for cid, off in index_offsets)
        body = struct.pack(
            "<QQQQ", chunk.start_ns, chunk.end_ns, chunk_start, chunk_end - chunk_start
        )
        body += struct.pack("<I", len(offsets)) + offsets
        body += struct.pack("<Q", self._file.tell() - chunk_end) + _string(self.compression)
        body += struct.pack("<QQ", stored_size, chunk.size)
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, body))

    def describe(self) -> metadata.FileMeta:
        """The file as ``metadata.yaml`` lists it (topics in channel order)."""
        topics = [
            metadata.TopicMeta(
                c.topic,
                c.msgtype,
                self.counts[c.id],
                offered_qos_profiles=[],
                type_description_hash=c.type_description_hash,
            )
            for c in self.channels
        ]
        timed = sum(self.counts.values()) > 0
        start = self.start_ns if timed else 0
        return metadata.FileMeta(self.path, start, self.end_ns if timed else 0, topics)

    def close(self) -> metadata.FileMeta:
        """Write the last chunk, the metadata record, the summary and the footer."""
        self._close_chunk()
        meta = self.describe()
        info = metadata.document([meta], "mcap")["rosbag2_bagfile_information"]
        # rosbag2 keeps the bag's metadata in the file too (a reader without metadata.yaml)
        text = yaml.dump(info, Dumper=_DUMPER, sort_keys=False)
        write = self._file.write
        metadata_start = self._file.tell()
        write(_record(OP_METADATA, _string("rosbag2") + _string_map({"serialized_metadata": text})))
        metadata_end = self._file.tell()
        write(_record(OP_DATA_END, struct.pack("<I", 0)))
        groups: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b"".join(record for _, record in self.schemas.values())),
            (OP_CHANNEL, b"".join(self._channel_records)),
            (OP_STATISTICS, _record(OP_STATISTICS, self._statistics())),
            (OP_CHUNK_INDEX, b"".join(self._chunk_indexes)),
            (
                OP_METADATA_INDEX,
                _record(
                    OP_METADATA_INDEX,
                    struct.pack("<QQ", metadata_start, metadata_end - metadata_start)
                    + _string("rosbag2"),
                ),
            ),
        ]
        summary_start = self._file.tell()
        summary_offsets = []
        for opcode, records in groups:
            if records:
                summary_offsets.append(
                    _record(
                        OP_SUMMARY_OFFSET,
                        struct.pack("<BQQ", opcode, self._file.tell(), len(records)),
                    )
                )
                write(records)
        summary_offset_start = self._file.tell()
        write(b"".join(summary_offsets))
        write(_record(OP_FOOTER, struct.pack("<QQI", summary_start, summary_offset_start, 0)))
        write(MCAP_MAGIC)
        self._file.close()
        return meta

    def _statistics(self) -> bytes:
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(self.counts.items()))
        timed = sum(self.counts.values()) > 0
        return (
            struct.pack(
                "<QHIIIIQQI",
                sum(self.counts.values()),
                len(self.schemas),
                len(self.channels),
                0,  # attachments
                1,  # metadata records: rosbag2
                len(self._chunk_indexes),
                self.start_ns if timed else 0,
                self.end_ns if timed else 0,
                len(counts),
            )
            + counts
        )

    def abort(self) -> None:
        """Close without summary (the file is then incomplete; ``bag reindex`` recovers it)."""
        with suppress(OSError):  # what is still buffered may not fit either
            self._file.close()
