"""One rosbag2 MCAP file, framed here and nowhere else: every MCAP byte vib_twin writes.

The format (https://mcap.dev/spec, profile ``ros2``; constants in
:mod:`vib_twin.bag.mcap_format`): the header; a data section of chunks, each followed by its
message indexes, the schema and channel records inside the chunks (so a scan of the chunks
alone, as ``vib-twin bag reindex`` does, finds them); the ``rosbag2`` metadata record; then
the summary (schemas, channels, statistics, chunk indexes, metadata index), its summary
offsets and the footer.

Messages come three ways: one at a time, a run of one channel's messages
(:meth:`McapFile.write_topic`, the recorder's passes), or a :class:`RecordBlock` of rows of
fixed-size records, one per channel in every row (an offline segment whose topics share
their stamps): a block goes to the file as slices of one array, its message indexes computed,
not collected. One rule closes a chunk: once its uncompressed records reach ``CHUNK_SIZE``
(a recorder's pass may hold it open to the pass's end). Every chunk carries the CRC-32 of its
uncompressed records, checked wherever a chunk is read (:mod:`vib_twin.bag.chunk_crc`).

After a failed write the file is cut back to its last whole chunk
(:meth:`McapFile.keep_complete_chunks`) and ended with its summary, or without one.
"""

from __future__ import annotations

import os
import struct
import sys
from collections.abc import Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
from numpy.typing import NDArray

from vib_twin import __version__
from vib_twin.bag import metadata
from vib_twin.bag.chunk_crc import records_crc
from vib_twin.bag.mcap_format import (
    CHUNK_HEAD,
    CHUNK_SIZE,
    LOG_TIME_OFFSET,
    MAGIC,
    MESSAGE_HEAD,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    PROFILE,
    PUBLISH_TIME_OFFSET,
    RECORD_HEAD,
)

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

    from vib_twin.ros_interface import MessageColumns
    from vib_twin.runs import TopicBatch

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

LIBRARY = f"vib_twin-{__version__}"
_NO_TIME = 2**64 - 1
_NO_LIMIT = 2**64
# what ends a file that has no summary: DataEnd (crc 0), a footer pointing to no summary
_END_WITHOUT_SUMMARY = (
    RECORD_HEAD.pack(OP_DATA_END, 4)
    + struct.pack("<I", 0)
    + RECORD_HEAD.pack(OP_FOOTER, 20)
    + struct.pack("<QQI", 0, 0, 0)
    + MAGIC
)


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    return struct.pack("<I", len(data)) + data


def _string_map(entries: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in entries.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return RECORD_HEAD.pack(opcode, len(body)) + body


@dataclass(frozen=True)
class RecordBlock:
    """N rows of message records: row k holds one record per channel of ``records``, all at
    ``log_time_ns[k]``; ``data`` is (N, row size) bytes, exactly as they go to the file."""

    data: NDArray[np.uint8]
    log_time_ns: NDArray[np.int64]
    records: tuple[tuple[int, int], ...]  # (channel id, offset of its record in a row)


class RowRecords:
    """The message records of batches that share their stamps, a row per stamp: row k is
    message k of every channel in turn, each a record head and its CDR, filled straight
    from the batch's columns (or copied from its encoded rows)."""

    def __init__(self, channel_ids: Sequence[int], batches: Sequence[TopicBatch]) -> None:
        from vib_twin.bag.encode import layout_of, template  # the ROS message modules

        names: list[str] = []
        formats: list[object] = []
        offsets: list[int] = []
        records: list[tuple[int, int]] = []
        heads: list[NDArray[np.uint8]] = []
        size = 0
        for i, (channel_id, batch) in enumerate(zip(channel_ids, batches, strict=True)):
            if batch.encoded is None and batch.columns is not None:
                layout = layout_of(batch.columns)
                payload, body = layout.size, template(batch.columns, layout)
                kind: object = layout.dtype
            else:
                payload = batch.raw.shape[1]
                body, kind = np.zeros(payload, dtype=np.uint8), (np.uint8, (payload,))
            length = MESSAGE_HEAD.size - RECORD_HEAD.size + payload
            head = MESSAGE_HEAD.pack(OP_MESSAGE, length, channel_id, 0, 0, 0)  # times: per row
            heads += [np.frombuffer(head, dtype=np.uint8), body]
            names += [f"log_{i}", f"publish_{i}", f"message_{i}"]
            formats += ["<u8", "<u8", kind]
            offsets += [
                size + LOG_TIME_OFFSET,
                size + PUBLISH_TIME_OFFSET,
                size + MESSAGE_HEAD.size,
            ]
            records.append((channel_id, size))
            size += MESSAGE_HEAD.size + payload
        self.row_size = size
        self.records = tuple(records)
        self._template = np.concatenate(heads)
        self._row = np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": size}
        )
        self._buffer = np.empty((0, size), dtype=np.uint8)

    @staticmethod
    def key(channel_ids: Sequence[int], batches: Sequence[TopicBatch]) -> tuple[object, ...]:
        """What makes two segments' rows alike: channels, and per batch its layout (columns:
        the message type, frame and joint names; encoded rows: their size)."""
        kinds = tuple(
            _columns_kind(b.columns)
            if b.encoded is None and b.columns is not None
            else b.raw.shape[1]
            for b in batches
        )
        return (*channel_ids, *kinds)

    def block(
        self, batches: Sequence[TopicBatch], stamps: NDArray[np.int64], start: int, stop: int
    ) -> RecordBlock:
        """Rows ``start`` to ``stop``, in a buffer reused by the next call."""
        from vib_twin.bag.encode import fill

        n = stop - start
        if len(self._buffer) < n:
            self._buffer = np.empty((n, self.row_size), dtype=np.uint8)
        data = self._buffer[:n]
        data[:] = self._template
        table = data.view(self._row).reshape(n)
        part = stamps[start:stop]
        for i, batch in enumerate(batches):
            table[f"log_{i}"] = part
            table[f"publish_{i}"] = part
            if batch.encoded is None and batch.columns is not None:
                fill(table[f"message_{i}"], batch.columns, batch.topic, slice(start, stop))
            else:
                table[f"message_{i}"] = batch.raw[start:stop]
        return RecordBlock(data, part, self.records)


def _columns_kind(columns: MessageColumns) -> tuple[object, ...]:
    names = getattr(columns, "names", ())
    shapes = tuple(
        getattr(columns, f).shape[1]
        for f in ("position", "velocity", "effort")
        if getattr(columns, f, None) is not None
    )
    variances = getattr(columns, "variances", ())
    frame = getattr(columns, "frame_id", "")
    return (type(columns).__name__, frame, tuple(names), shapes, variances)


@dataclass
class _Chunk:
    """The chunk being filled: its records (bytes and array slices, in order) and, per
    channel, (log time, offset) pairs as (n, 2) arrays."""

    pieces: list[bytes | memoryview] = field(default_factory=list)
    size: int = 0
    start_ns: int = _NO_TIME
    end_ns: int = 0
    index: dict[int, list[NDArray[np.uint64]]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)

    def add(self, piece: bytes | memoryview) -> None:
        self.pieces.append(piece)
        self.size += len(piece)  # a memoryview is of uint8: its length is its bytes

    def add_index(self, channel_id: int, pairs: NDArray[np.uint64], start: int, end: int) -> None:
        self.index.setdefault(channel_id, []).append(pairs)
        self.counts[channel_id] = self.counts.get(channel_id, 0) + len(pairs)
        self.start_ns = min(self.start_ns, start)
        self.end_ns = max(self.end_ns, end)


@dataclass(frozen=True)
class _ChunkMark:
    """A closed chunk: where it ends in the file (message indexes included), its chunk
    index record, its messages per channel and their time span."""

    end: int
    chunk_index: bytes
    counts: dict[int, int]
    start_ns: int
    end_ns: int


class McapFile:
    """Writes one MCAP file; :meth:`close` returns its description for ``metadata.yaml``."""

    def __init__(self, path: Path, store: Typestore, compress: bool = False) -> None:
        self.path = Path(path)
        self.compression = "zstd" if compress else ""
        self._file: BinaryIO = self.path.open("xb")
        try:
            self._file.write(MAGIC + _record(OP_HEADER, _string(PROFILE) + _string(LIBRARY)))
            self._file.flush()  # the header is in the file before any chunk
        except OSError:
            with suppress(OSError):
                self._file.close()
            raise
        self.header_end = self.kept_end = self._file.tell()
        self._typestore = store
        self._schemas: dict[str, tuple[int, bytes]] = {}  # msgtype -> (id, schema record)
        self.channels: list[metadata.TopicMeta] = []  # channel id - 1
        self._channel_records: list[bytes] = []
        self.counts: dict[int, int] = {}
        self.start_ns = _NO_TIME
        self.end_ns = 0
        self._chunk = _Chunk()
        self._marks: list[_ChunkMark] = []

    @property
    def size(self) -> int:
        """Bytes in the file so far plus the pending (uncompressed) chunk."""
        return self._file.tell() + self._chunk.size

    def add_channel(self, topic: str, msgtype: str, qos: list[metadata.QosProfile]) -> int:
        """A channel for ``topic`` (its schema from the ROS 2 Jazzy typestore, the QoS its
        publishers offer); its id."""
        if msgtype not in self._schemas:
            encoding, text = metadata.message_definition(self._typestore, msgtype)
            schema_id = len(self._schemas) + 1
            body = struct.pack("<H", schema_id) + _string(msgtype) + _string(encoding)
            record = _record(OP_SCHEMA, body + _string(text))
            self._schemas[msgtype] = (schema_id, record)
            self._chunk.add(record)
        channel_id = len(self.channels) + 1
        body = struct.pack("<HH", channel_id, self._schemas[msgtype][0])
        body += _string(topic) + _string("cdr")
        body += _string_map({"offered_qos_profiles": metadata.qos_text(qos)})
        record = _record(OP_CHANNEL, body)
        digest = self._typestore.hash_rihs01(msgtype)
        self.channels.append(metadata.TopicMeta(topic, msgtype, 0, "cdr", qos, digest))
        self._channel_records.append(record)
        self.counts[channel_id] = 0
        self._chunk.add(record)
        return channel_id

    def write_topic(
        self,
        channel_id: int,
        stamps: Sequence[int],
        datas: Sequence[bytes],
        start: int,
        max_duration_ns: int | None,
        max_size: int | None,
        close_full: bool = True,
    ) -> int:
        """Write messages ``start``, ``start + 1`` ... of one channel; the index after the
        last one written. Message ``start`` is always written; a later one ends the run
        before it when it would stretch the file's messages over ``max_duration_ns`` or
        comes once the file (:attr:`size`) has ``max_size`` bytes (the caller splits the
        bag there). Without ``close_full`` a full chunk stays open (the caller closes it)."""
        chunk_bytes = CHUNK_SIZE if close_full else _NO_LIMIT
        limit = _NO_LIMIT if max_size is None else max_size
        span = max_duration_ns
        pack = MESSAGE_HEAD.pack
        lo, hi = self.start_ns, self.end_ns  # the file's so far
        end = len(stamps)
        k = start
        while k < end:
            chunk = self._chunk
            pieces = chunk.pieces
            offset = chunk.size
            base = self._file.tell()
            first = k
            pairs: list[int] = []
            while k < end:
                stamp = stamps[k]
                if k > start:
                    if base + offset >= limit:
                        break
                    if span is not None and (stamp - lo >= span or hi - stamp >= span):
                        break
                if span is not None:
                    lo, hi = min(lo, stamp), max(hi, stamp)
                data = datas[k]
                size = len(data)
                pieces.append(pack(OP_MESSAGE, size + 22, channel_id, 0, stamp, stamp))
                pieces.append(data)
                pairs += (stamp, offset)
                offset += size + MESSAGE_HEAD.size
                k += 1
                if offset >= chunk_bytes:
                    break
            if k == first:
                break
            chunk.size = offset
            run = stamps[first:k]
            lo_k, hi_k = min(run), max(run)
            chunk.add_index(channel_id, np.array(pairs, dtype=np.uint64).reshape(-1, 2), lo_k, hi_k)
            self._count(channel_id, k - first, lo_k, hi_k)
            if offset >= chunk_bytes:
                self.close_chunk()
            elif k < end:
                break  # a limit: the caller splits
        return k

    def write_block(self, block: RecordBlock) -> None:
        """Append the block's rows in chunks of whole rows; its memory may be reused once
        this returns (rows left in a pending chunk are copied)."""
        n, row_size = block.data.shape
        flat = block.data.reshape(-1)  # rows are contiguous: a chunk is a slice of them
        times = block.log_time_ns.astype(np.uint64)
        first = 0
        while first < n:
            take = min(n - first, self.rows_to_fill_chunk(row_size))
            rows = slice(first, first + take)
            base = self._chunk.size
            self._chunk.add(flat[first * row_size : (first + take) * row_size].data)
            chunk_times = times[rows]
            start, end = int(chunk_times[0]), int(chunk_times[-1])  # stamps non-decreasing
            steps = np.arange(take, dtype=np.uint64) * np.uint64(row_size)
            for channel_id, offset in block.records:
                pairs = np.empty((take, 2), dtype=np.uint64)
                pairs[:, 0] = chunk_times
                pairs[:, 1] = steps + np.uint64(base + offset)
                self._chunk.add_index(channel_id, pairs, start, end)
                self._count(channel_id, take, start, end)
            first += take
            if self._chunk.size >= CHUNK_SIZE:
                self.close_chunk()
        pieces = self._chunk.pieces
        if pieces and not isinstance(pieces[-1], bytes):
            pieces[-1] = bytes(pieces[-1])

    def rows_to_fill_chunk(self, row_size: int) -> int:
        """How many rows of ``row_size`` bytes complete the pending chunk (at least 1)."""
        return max(1, -(-(CHUNK_SIZE - self._chunk.size) // row_size))

    def _count(self, channel_id: int, n: int, start_ns: int, end_ns: int) -> None:
        self.counts[channel_id] += n
        self.start_ns = min(self.start_ns, start_ns)
        self.end_ns = max(self.end_ns, end_ns)

    def close_chunk_if_full(self) -> None:
        if self._chunk.size >= CHUNK_SIZE:
            self.close_chunk()

    def flush(self) -> None:
        """Close the pending chunk (if it holds messages) and hand the bytes to the OS."""
        if self._chunk.index:
            self.close_chunk()
        self._file.flush()

    def close_chunk(self) -> None:
        chunk, self._chunk = self._chunk, _Chunk()
        if not chunk.pieces:
            return
        if not chunk.index:  # schemas and channels only: no times to state
            chunk.start_ns = chunk.end_ns = 0
        records: list[bytes | memoryview] = chunk.pieces
        if len(records) > 16:  # many small pieces: one buffer, one CRC call, one write
            records = [b"".join(records)]
        crc = records_crc(records)
        if self.compression:
            records = [zstd.compress(b"".join(records))]
        stored = sum(map(len, records))
        head = CHUNK_HEAD.pack(chunk.start_ns, chunk.end_ns, chunk.size, crc)
        head += _string(self.compression) + struct.pack("<Q", stored)
        write = self._file.write
        chunk_start = self._file.tell()
        write(RECORD_HEAD.pack(OP_CHUNK, len(head) + stored) + head)
        for piece in records:
            write(piece)
        chunk_end = self._file.tell()
        index_offsets = []
        for channel_id in sorted(chunk.index):
            parts = chunk.index[channel_id]
            pairs = parts[0] if len(parts) == 1 else np.concatenate(parts)
            index_offsets.append(struct.pack("<HQ", channel_id, self._file.tell()))
            body = struct.pack("<HI", channel_id, pairs.nbytes)
            write(RECORD_HEAD.pack(OP_MESSAGE_INDEX, len(body) + pairs.nbytes) + body)
            write(pairs.astype("<u8", copy=False).tobytes())
        offsets = b"".join(index_offsets)
        body = struct.pack(
            "<QQQQ", chunk.start_ns, chunk.end_ns, chunk_start, chunk_end - chunk_start
        )
        body += struct.pack("<I", len(offsets)) + offsets
        body += struct.pack("<Q", self._file.tell() - chunk_end) + _string(self.compression)
        body += struct.pack("<QQ", stored, chunk.size)
        self._marks.append(
            _ChunkMark(
                self._file.tell(),
                _record(OP_CHUNK_INDEX, body),
                chunk.counts,
                chunk.start_ns,
                chunk.end_ns,
            )
        )

    def describe(self) -> metadata.FileMeta:
        """The file as ``metadata.yaml`` lists it (topics in channel order)."""
        return metadata.file_meta(self.path, self.channels, self.counts, self.start_ns, self.end_ns)

    def close(self, custom_data: dict[str, str] | None = None) -> metadata.FileMeta:
        """Write the last chunk, the metadata record, the summary and the footer."""
        self.close_chunk()
        meta = self.describe()
        self._end(meta, custom_data)
        return meta

    def _end(self, meta: metadata.FileMeta, custom_data: dict[str, str] | None) -> None:
        text = metadata.in_file(meta, "mcap", custom_data)
        write = self._file.write
        metadata_start = self._file.tell()
        write(_record(OP_METADATA, _string("rosbag2") + _string_map({"serialized_metadata": text})))
        metadata_end = self._file.tell()
        write(_record(OP_DATA_END, struct.pack("<I", 0)))
        metadata_index = struct.pack("<QQ", metadata_start, metadata_end - metadata_start)
        groups: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b"".join(record for _, record in self._schemas.values())),
            (OP_CHANNEL, b"".join(self._channel_records)),
            (OP_STATISTICS, _record(OP_STATISTICS, self._statistics(meta))),
            (OP_CHUNK_INDEX, b"".join(mark.chunk_index for mark in self._marks)),
            (OP_METADATA_INDEX, _record(OP_METADATA_INDEX, metadata_index + _string("rosbag2"))),
        ]
        summary_start = self._file.tell()
        summary_offsets = []
        for opcode, records in groups:
            if records:
                where = struct.pack("<BQQ", opcode, self._file.tell(), len(records))
                summary_offsets.append(_record(OP_SUMMARY_OFFSET, where))
                write(records)
        summary_offset_start = self._file.tell()
        write(b"".join(summary_offsets))
        write(_record(OP_FOOTER, struct.pack("<QQI", summary_start, summary_offset_start, 0)))
        write(MAGIC)
        self._file.close()

    def _statistics(self, meta: metadata.FileMeta) -> bytes:
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(self.counts.items()))
        # messages, schemas, channels, 0 attachments, 1 metadata record (rosbag2), chunks,
        # message start and end time, then the per-channel counts
        return struct.pack(
            "<QHIIIIQQI", meta.message_count, len(self._schemas), len(self.channels), 0, 1,
            len(self._marks), meta.start_ns, meta.end_ns, len(counts),
        ) + counts  # fmt: skip

    def keep_complete_chunks(self) -> metadata.FileMeta:
        """After a failed write: close the file, cut it after the last chunk that reached
        it whole with its message indexes (freeing the space of a partial one) and make
        this writer describe only what is kept; that description.

        The file is stat'ed, not trusted to ``tell``: what the failed buffered write held
        never reached it."""
        with suppress(OSError):
            self._file.close()  # flushing its buffer fails again; the data is dropped
        size = self.path.stat().st_size
        self._marks = [mark for mark in self._marks if mark.end <= size]  # a prefix
        end = self._marks[-1].end if self._marks else self.header_end
        self._chunk = _Chunk()
        self.counts = dict.fromkeys(self.counts, 0)
        for mark in self._marks:
            for cid, count in mark.counts.items():
                self.counts[cid] += count
        timed = [mark for mark in self._marks if mark.counts]
        self.start_ns = min((m.start_ns for m in timed), default=_NO_TIME)
        self.end_ns = max((m.end_ns for m in timed), default=0)
        os.truncate(self.path, end)
        self.kept_end = end
        self._file = self.path.open("ab")  # at the end: where the summary goes
        return self.describe()

    def end_after_failure(self, custom_data: dict[str, str] | None) -> bool | None:
        """Close a file :meth:`keep_complete_chunks` cut back: its summary and footer
        (True); if they do not fit, DataEnd and a footer without summary (False); if even
        that does not fit, nothing after its last chunk (None: ``bag reindex`` ends it)."""
        try:
            self._end(self.describe(), custom_data)
            return True
        except OSError:
            pass
        with suppress(OSError):
            self._file.close()
        try:
            os.truncate(self.path, self.kept_end)
            with self.path.open("ab") as file:
                file.write(_END_WITHOUT_SUMMARY)
        except OSError:
            with suppress(OSError):
                os.truncate(self.path, self.kept_end)
            return None
        return False

    def abort(self) -> None:
        """Close without summary (the file is then incomplete; ``bag reindex`` recovers it)."""
        with suppress(OSError):  # what is still buffered may not fit either
            self._file.close()
