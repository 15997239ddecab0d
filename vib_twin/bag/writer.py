"""rosbag2 bags (MCAP by default) written with ``rosbags``, pinned to ROS 2 Jazzy types.

A bag may be split into several files, like rosbag2 (``--max-bag-duration`` /
``--max-bag-size``): ``NAME_0.mcap``, ``NAME_1.mcap`` ... in the one bag directory and one
``metadata.yaml`` listing them all, rewritten at every split. rosbags' Writer writes one file
per bag directory, so each file is written by its own rosbags Writer whose storage is given
the file name (:class:`_FileWriter`); the bag's ``metadata.yaml`` is merged from theirs.

MCAP chunks are closed and flushed to the operating system at least every
``flush_interval_s`` (the recorder: 0.5 s), so a writer killed with SIGKILL leaves at most that
much data unwritten; ``vib-twin bag reindex`` recovers the rest.
"""

from __future__ import annotations

import struct
import sys
import time
from collections import defaultdict
from collections.abc import Sequence
from enum import StrEnum
from io import BytesIO
from itertools import chain
from pathlib import Path, PosixPath
from types import TracebackType
from typing import Any, cast

import yaml
from rosbags.interfaces import Connection
from rosbags.rosbag2 import (
    CompressionFormat,
    CompressionMode,
    StoragePlugin,
    Writer,
    WriterError,
)
from rosbags.rosbag2.storage_mcap import (
    McapWriter,
    PendingChunk,
    write_record,
    write_string,
    write_uint32,
    write_uint64,
)
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from vib_twin.bag import metadata

if sys.version_info >= (3, 14):
    pass
else:
    pass
from vib_twin.bag.errors import BagError

# Jazzy, not rosbags' LATEST (Kilted), so type hashes match what Jazzy nodes offer.
TYPESTORE_NAME = Stores.ROS2_JAZZY
MCAP_MAGIC = b"\x89MCAP\x30\r\n"
# an MCAP message record's head: opcode 0x05, content length, channel id, sequence, log
# time, publish time (rosbags writes both times as the log time, sequence 0)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_INDEX_HEAD = struct.Struct("<BQHI")  # message index: opcode 0x07, length, channel, bytes
_INDEX_OFFSET = struct.Struct("<HQ")  # a chunk index's channel id and message index offset
_CHUNK_BYTES = 2**20  # rosbags closes a chunk once it holds more than this
_NO_LIMIT = 2**64


def typestore() -> Typestore:
    return get_typestore(TYPESTORE_NAME)


class Storage(StrEnum):
    MCAP = "mcap"
    SQLITE3 = "sqlite3"


STORAGE_PLUGINS = {Storage.MCAP: StoragePlugin.MCAP, Storage.SQLITE3: StoragePlugin.SQLITE3}
EXTENSIONS = {Storage.MCAP: ".mcap", Storage.SQLITE3: ".db3"}


class _FileName(PosixPath):
    """The path rosbags' MCAP storage derives its file from: it writes ``DIR / f"{DIR.name}
    .mcap"``; joining anything to this path gives the file we name instead."""

    target: Path

    def __truediv__(self, other: Any) -> Path:  # type: ignore[override]  # on purpose
        return self.target


class _NamedMcapWriter(McapWriter):
    """rosbags' MCAP storage (rosbags 0.11.9, pinned), writing to the file we name."""

    def __init__(self, file: Path, compression: CompressionMode) -> None:
        named = _FileName(file.parent)
        named.target = file
        super().__init__(named, compression)
        assert self.path == file

    def flush(self) -> None:
        """Close the pending chunk (if it holds messages) and hand the bytes to the OS."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()

    @property
    def size(self) -> int:
        """Bytes in the file so far plus the pending (uncompressed) chunk."""
        return self.bio.tell() + self.chunk.bio.tell()

    def close_chunk(self) -> None:
        """rosbags' ``close_chunk`` (0.11.9), the same bytes, with each channel's message
        index packed in one call instead of two calls per message (a third of the write
        cost per message on the batch path)."""
        pending = self.chunk
        rec = BytesIO()
        write_uint64(rec, pending.message_start_time)
        write_uint64(rec, pending.message_end_time)
        write_uint64(rec, pending.bio.tell())
        write_uint32(rec, 0)
        compressed = self.compressor(pending.bio.getvalue())
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        rec.write(compressed)
        chunk_start = self.bio.tell()
        write_record(self.bio, 0x06, rec)
        chunk_end = self.bio.tell()
        offsets: list[tuple[int, int]] = []
        for cid, msgs in pending.msgs.items():
            offsets.append((cid, self.bio.tell()))
            size = 16 * len(msgs)
            self.bio.write(_INDEX_HEAD.pack(0x07, size + 6, cid, size))
            self.bio.write(struct.pack(f"<{2 * len(msgs)}Q", *chain.from_iterable(msgs)))
        rec = BytesIO()
        write_uint64(rec, pending.message_start_time)
        write_uint64(rec, pending.message_end_time)
        write_uint64(rec, chunk_start)
        write_uint64(rec, chunk_end - chunk_start)
        write_uint32(rec, len(offsets) * 10)
        for cid, offset in offsets:
            rec.write(_INDEX_OFFSET.pack(cid, offset))
        write_uint64(rec, self.bio.tell() - chunk_end)
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        write_uint64(rec, pending.bio.tell())
        self.chunks.append(rec)
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))

    def write_run(
        self,
        connection: Connection,
        stamps: Sequence[int],
        datas: Sequence[bytes],
        start: int,
        max_duration_ns: int | None,
        max_size: int,
        close_full: bool = True,
    ) -> int:
        """Write messages ``start``, ``start + 1`` ... of one connection; the index after the
        last one written.

        The records, chunking (a chunk closes once it holds more than 1 MiB), message
        indexes and statistics of rosbags' ``write`` per message, with the bookkeeping done
        once per run. Message ``start`` is always written; a later one ends the run before
        it when it would stretch the file's messages over ``max_duration_ns`` or comes when
        the file (:attr:`size`) has ``max_size`` bytes (the caller splits the bag there).
        Without ``close_full`` a full chunk stays open (the caller closes it).
        """
        chunk_bytes = _CHUNK_BYTES if close_full else _NO_LIMIT
        cid = connection.id
        pack = _MESSAGE_HEAD.pack
        end = len(stamps)
        lo, hi = self.message_start_time, self.message_end_time  # the file's so far
        span = max_duration_ns
        k = start
        while k < end:
            chunk = self.chunk
            bio = chunk.bio
            write = bio.write
            index = chunk.msgs[cid]
            offset = bio.tell()
            base = self.bio.tell()
            first = k
            while k < end:
                stamp = stamps[k]
                if k > start:
                    if base + offset >= max_size:
                        break
                    if span is not None and (stamp - lo >= span or hi - stamp >= span):
                        break
                if span is not None:
                    lo, hi = min(lo, stamp), max(hi, stamp)
                data = datas[k]
                size = len(data)
                write(pack(5, size + 22, cid, 0, stamp, stamp))
                write(data)
                index.append((stamp, offset))
                offset += size + 31
                k += 1
                if offset > chunk_bytes:
                    break
            if k == first:
                break
            run_lo, run_hi = min(stamps[first:k]), max(stamps[first:k])
            chunk.message_start_time = min(run_lo, chunk.message_start_time)
            chunk.message_end_time = max(run_hi, chunk.message_end_time)
            self.message_start_time = min(run_lo, self.message_start_time)
            self.message_end_time = max(run_hi, self.message_end_time)
            self.channel_stats[cid] += k - first
            if offset > chunk_bytes:
                self.close_chunk()
            elif k < end:
                break  # a limit: the caller splits
        return k


class _NamedSqlite3Writer(Sqlite3Writer):
    """rosbags' sqlite3 storage, writing to the file we name, usable from another thread."""

    def __init__(self, file: Path, compression: CompressionMode) -> None:
        import sqlite3

        named = _FileName(file.parent)
        named.target = file
        super().__init__(named, compression)
        # the recorder's writer thread writes; the main thread adds topics (under a lock):
        # reopen the database (rosbags created it) without sqlite3's same-thread check
        self.conn.close()
        self.conn = sqlite3.connect(f"file:{self.path}", uri=True, check_same_thread=False)
        self.cursor = self.conn.cursor()


class _FileWriter(Writer):
    """A rosbags Writer for one file of a bag directory that may already exist.

    Its own ``metadata.yaml`` (describing this file alone) goes to a hidden side file that
    :class:`BagWriter` reads and removes.
    """

    def __init__(self, file: Path, storage: Storage, compress: bool) -> None:
        plugin = STORAGE_PLUGINS[storage]
        super().__init__(file.with_name(f".{file.name}.writer"), version=9, storage_plugin=plugin)
        self.file = file
        self.metapath = file.with_name(f".{file.name}.metadata.yaml")
        if compress:
            # zstd inside the storage (MCAP chunks): readers need no extra step
            self.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)

    def open(self) -> None:
        self.file.parent.mkdir(parents=True, exist_ok=True)
        if self.file.exists():
            raise WriterError(f"{self.file} exists already, not overwriting.")
        cls = _NamedMcapWriter if self.storage_plugin == StoragePlugin.MCAP else _NamedSqlite3Writer
        self.storage = cls(self.file, self.compression_mode)

    def close_and_describe(self) -> metadata.FileMeta:
        self.close()
        doc = yaml.safe_load(self.metapath.read_text("utf8"))
        self.metapath.unlink()
        return metadata.from_rosbags(self.file, doc)


class BagWriter:
    """Writes already-serialized (CDR) messages; ``metadata.yaml`` appears on close.

    ``max_duration_ns`` / ``max_size_bytes`` split the bag into ``NAME_0``, ``NAME_1`` ...
    files (a file is closed before the message that would make it longer than
    ``max_duration_ns`` of bag time or larger than ``max_size_bytes``); without them the one
    file is ``NAME.mcap`` / ``NAME.db3``. ``flush_interval_s`` bounds how long written
    messages wait in memory (MCAP chunks) before they reach the file.
    """

    def __init__(
        self,
        path: Path,
        storage: Storage = Storage.MCAP,
        compress: bool = False,
        *,
        max_duration_ns: int | None = None,
        max_size_bytes: int | None = None,
        flush_interval_s: float | None = None,
    ) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(
                f"output bag {self.path} already exists; choose another path or remove it"
            )
        if compress and storage == Storage.SQLITE3:
            raise BagError(
                f"bag {self.path}: compression (zstd chunks) needs the mcap storage, not sqlite3"
            )
        for name, value in (("max duration", max_duration_ns), ("max size", max_size_bytes)):
            if value is not None and value <= 0:
                raise BagError(f"bag {self.path}: {name} {value!r} must be > 0 (or not given)")
        self.storage = storage
        self.compress = compress
        self.max_duration_ns = max_duration_ns
        self.max_size_bytes = max_size_bytes
        self.flush_interval_s = flush_interval_s
        self.split = max_duration_ns is not None or max_size_bytes is not None
        self._typestore = typestore()
        self._types: dict[str, str] = {}  # topic -> msgtype, in order of add_topic
        self._connections: dict[str, Connection] = {}
        self._file: _FileWriter | None = None
        self._file_start_ns: int | None = None
        self._file_payload = 0
        self._last_flush = time.monotonic()
        self.closed_files: list[metadata.FileMeta] = []
        self.counts: dict[str, int] = {}
        self._open = False

    @property
    def files(self) -> list[Path]:
        done = [f.path for f in self.closed_files]
        return done + ([self._file.file] if self._file is not None else [])

    def _next_file(self) -> Path:
        name = self.path.name
        if not self.split:
            return self.path / f"{name}{EXTENSIONS[self.storage]}"
        return self.path / f"{name}_{len(self.closed_files)}{EXTENSIONS[self.storage]}"

    def _start_file(self) -> None:
        writer = _FileWriter(self._next_file(), self.storage, self.compress)
        try:
            writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        self._file = writer
        self._file_start_ns = None
        self._file_payload = 0
        self._connections = {
            topic: writer.add_connection(topic, msgtype, typestore=self._typestore)
            for topic, msgtype in self._types.items()
        }

    def _finish_file(self) -> None:
        if self._file is None:
            return
        writer, self._file = self._file, None
        self.closed_files.append(writer.close_and_describe())
        metadata.write(self.path, self.closed_files, self.storage.value)

    def open(self) -> BagWriter:
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        self._start_file()
        self._open = True
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def add_topic(self, topic: str, msgtype: str) -> None:
        if topic in self._types:
            return
        if msgtype not in self._typestore.fielddefs:
            raise BagError(
                f"topic {topic}: message type {msgtype!r} is unknown to the ROS 2 Jazzy "
                "typestore; cannot record it"
            )
        self._types[topic] = msgtype
        self.counts[topic] = 0
        if self._file is not None:
            self._connections[topic] = self._file.add_connection(
                topic, msgtype, typestore=self._typestore
            )

    def has_topic(self, topic: str) -> bool:
        return topic in self._types

    def _file_size(self) -> int:
        assert self._file is not None
        storage: Any = self._file.storage
        if isinstance(storage, _NamedMcapWriter):
            return storage.size
        return self._file_payload

    def _should_split(self, timestamp_ns: int) -> bool:
        """Whether the message must open a new file: the current one has messages, and
        this one would stretch them over ``max_duration_ns`` (from the earliest to the
        latest stamp, whatever order they come in: the recorder writes topic by topic) or
        the file has ``max_size_bytes`` already."""
        if self._file_start_ns is None:
            return False
        if self.max_duration_ns is not None:
            assert self._file is not None
            lo = min(self._file.min_timestamp, timestamp_ns)
            hi = max(self._file.max_timestamp, timestamp_ns)
            if hi - lo >= self.max_duration_ns:
                return True
        return self.max_size_bytes is not None and self._file_size() >= self.max_size_bytes

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        timestamp_ns = int(timestamp_ns)
        if self.split and self._should_split(timestamp_ns):
            self._finish_file()
            self._start_file()
        assert self._file is not None
        self._file.write(self._connections[topic], timestamp_ns, data)
        if self._file_start_ns is None:
            self._file_start_ns = timestamp_ns
        self._file_payload += len(data) + 31  # message record framing
        self.counts[topic] += 1
        if self.flush_interval_s is not None:
            self.tick()

    def write_batch(self, topic: str, stamps: Sequence[int], datas: Sequence[bytes]) -> None:
        """Write several messages of one topic, in order: the bag :meth:`write` makes of
        them one by one (the same bytes: records, chunks, splits, counts, metadata), at a
        fraction of the cost per message on MCAP (sqlite3: :meth:`write` per message).
        Flushes (like :meth:`write`) are checked once per batch."""
        self._write_topic(topic, stamps, datas, close_full=True)
        if self.flush_interval_s is not None:
            self.tick()

    def write_pass(self, batches: Sequence[tuple[str, Sequence[int], Sequence[bytes]]]) -> None:
        """Write one pass of a recorder, a batch per topic, as :meth:`write_batch` each,
        except that a full MCAP chunk (> 1 MiB) is closed only after the whole pass: the
        file then only ever holds whole passes, so one cut short by SIGKILL has every topic
        up to about the same moment (a chunk may grow past 1 MiB by one pass)."""
        for topic, stamps, datas in batches:
            self._write_topic(topic, stamps, datas, close_full=False)
        storage = None if self._file is None else self._file.storage
        if isinstance(storage, _NamedMcapWriter) and storage.chunk.bio.tell() > _CHUNK_BYTES:
            storage.close_chunk()
        if self.flush_interval_s is not None:
            self.tick()

    def _write_topic(
        self, topic: str, stamps: Sequence[int], datas: Sequence[bytes], close_full: bool
    ) -> None:
        end = len(stamps)
        if len(datas) != end:
            raise BagError(f"topic {topic}: {end} stamps for {len(datas)} messages")
        if not end:
            return
        assert self._file is not None
        if not isinstance(self._file.storage, _NamedMcapWriter):
            for stamp, data in zip(stamps, datas, strict=True):
                self.write(topic, stamp, data)
            return
        max_size = _NO_LIMIT if self.max_size_bytes is None else self.max_size_bytes
        k = 0
        while k < end:
            if self.split and self._should_split(int(stamps[k])):
                self._finish_file()
                self._start_file()
            file = self._file
            assert file is not None
            storage = cast(_NamedMcapWriter, file.storage)
            if self._file_start_ns is None:
                self._file_start_ns = int(stamps[k])
            connection = self._connections[topic]
            done = storage.write_run(
                connection, stamps, datas, k, self.max_duration_ns, max_size, close_full
            )
            count = done - k
            run = stamps[k:done] if count < end else stamps
            file.counts[connection.id] += count
            file.min_timestamp = min(file.min_timestamp, min(run))
            file.max_timestamp = max(file.max_timestamp, max(run))
            self._file_payload += sum(map(len, datas[k:done])) + 31 * count
            self.counts[topic] += count
            k = done

    def tick(self) -> None:
        """Flush if the last flush is older than ``flush_interval_s`` (call when idle too)."""
        if self.flush_interval_s is None:
            return
        now = time.monotonic()
        if now - self._last_flush >= self.flush_interval_s:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        """Write the pending MCAP chunk to the file now (sqlite3 commits on close)."""
        if self._file is not None and isinstance(self._file.storage, _NamedMcapWriter):
            self._file.storage.flush()

    def close(self) -> None:
        if self._open:
            self._open = False
            self._finish_file()
