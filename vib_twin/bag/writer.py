"""rosbag2 bags (MCAP by default) written with ``rosbags``, pinned to ROS 2 Jazzy types.

A bag may be split into several files, like rosbag2 (``--max-bag-duration`` /
``--max-bag-size``): ``NAME_0.mcap``, ``NAME_1.mcap`` ... in the one bag directory and one
``metadata.yaml`` listing them all, rewritten at every split. rosbags' Writer writes one file
per bag directory, so each file is written by its own rosbags Writer whose storage is given
the file name (:class:`_FileWriter`); the bag's ``metadata.yaml`` is merged from theirs.

MCAP chunks are closed and flushed to the operating system at least every
``flush_interval_s`` (the recorder: 0.5 s; sqlite3 commits then), so a writer killed with
SIGKILL leaves at most that much data unwritten; ``vib-twin bag reindex`` recovers the rest.

A write that fails (no space left, an I/O error) stops the writer and closes the bag with what
reached its files whole: an MCAP file is cut back after its last complete chunk (with its
message indexes; that frees the space of the partial one) and given its summary and footer,
or, if even the summary does not fit, a DataEnd record and a footer without summary (the MCAP
spec allows it; rosbags and the ``mcap`` reader then scan the chunks); a sqlite3 file is rolled
back to its last commit. ``metadata.yaml`` then lists exactly the messages kept (written
before the summary, which may take the last free space), and the
:class:`~vib_twin.bag.errors.BagWriteError` says what was kept and what to do. While a bag
is open, a hidden ``.space_reserve`` file (64 KiB) holds disk space for that; it is freed
then and on close (a SIGKILLed writer leaves it behind).

An existing output path is refused unless ``overwrite``; even then only a bag directory is
replaced (see :func:`not_a_bag`), and the old bag is removed only once the new one started.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
import sqlite3
import struct
import time
import zlib
from collections import defaultdict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from enum import StrEnum
from io import BytesIO
from itertools import chain
from pathlib import Path, PosixPath
from types import TracebackType
from typing import Any, cast

import yaml
from rosbags.interfaces import Connection, ConnectionExtRosbag2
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
from vib_twin.bag.errors import BagError, BagWriteError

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
# what ends an MCAP file that has no summary: DataEnd (crc 0), a footer pointing to no
# summary, the magic
_END_WITHOUT_SUMMARY = (
    struct.pack("<BQI", 0x0F, 4, 0) + struct.pack("<BQQQI", 0x02, 20, 0, 0, 0) + MCAP_MAGIC
)


class Ending(StrEnum):
    """How a file closed after a failed write ends."""

    SUMMARY = "summary"  # complete: summary and footer
    NO_SUMMARY = "no summary"  # DataEnd and a footer without summary: readers scan it
    NO_FOOTER = "no footer"  # cut after its last complete chunk: ``bag reindex`` ends it


# a full disk, a full quota and a file past RLIMIT_FSIZE all mean "no space" to the user
NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
_WRITE_ERRORS = (OSError, sqlite3.Error)
# what a bag directory may hold: metadata (and reindex's backups, a writer's temporary
# files), storage files (and reindex's damaged originals, sqlite3's journals)
_BAG_FILE = re.compile(
    r"metadata\.yaml(\.tmp|\.bak(\.\d+)?)?|.+\.mcap(\.damaged)?|.+\.db3(-journal|-wal|-shm)?"
    r"|\..+\.metadata\.yaml(\.tmp)?|\.space_reserve"
)
_BAG_CORE_FILE = re.compile(r"metadata\.yaml|.+\.mcap|.+\.db3")
_BAG_DIRECTORY = re.compile(r"\.reindex_.+")  # reindex's temporary bag
# Disk space the writer holds while it writes, freed for closing the bag when the disk is
# full: metadata.yaml, the end of the file (a summary if it fits)
RESERVE_FILE = ".space_reserve"
RESERVE_BYTES = 64 * 1024


def typestore() -> Typestore:
    return get_typestore(TYPESTORE_NAME)


class Storage(StrEnum):
    MCAP = "mcap"
    SQLITE3 = "sqlite3"


STORAGE_PLUGINS = {Storage.MCAP: StoragePlugin.MCAP, Storage.SQLITE3: StoragePlugin.SQLITE3}
EXTENSIONS = {Storage.MCAP: ".mcap", Storage.SQLITE3: ".db3"}


def not_a_bag(path: Path) -> str:
    """Why ``path`` is not a bag directory the writers may replace ('' if it is one): a
    directory holding ``metadata.yaml`` and/or ``.mcap`` / ``.db3`` files and nothing that
    a bag writer or ``bag reindex`` does not make (an empty directory too: nothing is lost)."""
    if path.is_symlink():
        return "is a symbolic link, not a bag directory"
    if not path.is_dir():
        return "is a file, not a bag directory"
    try:
        entries = sorted(path.iterdir())
    except OSError as exc:
        return f"cannot be listed ({exc})"
    foreign = [
        e.name
        for e in entries
        if e.is_symlink()
        or not (_BAG_DIRECTORY.fullmatch(e.name) if e.is_dir() else _BAG_FILE.fullmatch(e.name))
    ]
    if foreign:
        more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        return f"holds {', '.join(foreign[:3])}{more}, which no bag writer makes"
    if entries and not any(_BAG_CORE_FILE.fullmatch(e.name) for e in entries):
        return "holds no metadata.yaml, .mcap or .db3 file"
    return ""


def check_output(path: Path, overwrite: bool) -> None:
    """Refuse a new bag at ``path`` if anything is there, unless ``overwrite`` and it is a
    bag directory (:func:`not_a_bag`)."""
    path = Path(path)
    if not (path.exists() or path.is_symlink()):
        return
    if not overwrite:
        raise BagError(
            f"output bag {path} already exists; pass --force to overwrite it, "
            "or choose another path"
        )
    reason = not_a_bag(path)
    if reason:
        raise BagError(
            f"output bag {path} exists and {reason}; not overwriting it, even with --force: "
            "choose another path"
        )


@contextmanager
def new_bag_directory(path: Path, overwrite: bool) -> Iterator[Path]:
    """Make the directory of a new bag for the block, which starts its first file.

    With ``overwrite``, a bag already at ``path`` (checked with :func:`check_output`) is
    moved aside first; it is put back if the block fails and removed once it succeeded, so
    the old bag goes only when the new one has started. A failed block's new directory (an
    empty file at most) is removed.
    """
    path = Path(path)
    old = _move_aside(path) if overwrite and (path.exists() or path.is_symlink()) else None
    try:
        path.mkdir(parents=True)
    except OSError as exc:
        _put_back(old, path)
        raise BagError(f"cannot create bag {path}: {exc}") from None
    try:
        yield path
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)
        _put_back(old, path)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _move_aside(path: Path) -> Path:
    check_output(path, overwrite=True)
    # beside it (a rename, never a copy), under a short name: any bag name still fits
    n, aside = 0, path.with_name(f".vib_twin_replaced_{os.getpid()}")
    while aside.exists() or aside.is_symlink():
        n += 1
        aside = path.with_name(f".vib_twin_replaced_{os.getpid()}_{n}")
    try:
        path.rename(aside)
    except OSError as exc:
        raise BagError(f"cannot replace output bag {path}: {exc}") from None
    return aside


def _put_back(old: Path | None, path: Path) -> None:
    if old is None:
        return
    try:
        old.rename(path)
    except OSError as exc:
        raise BagError(
            f"cannot put the old bag {path} back from {old} ({exc}); it is still there"
        ) from None


class _FileName(PosixPath):
    """The path rosbags' MCAP storage derives its file from: it writes ``DIR / f"{DIR.name}
    .mcap"``; joining anything to this path gives the file we name instead."""

    target: Path

    def __truediv__(self, other: Any) -> Path:  # type: ignore[override]  # on purpose
        return self.target


@dataclass(frozen=True)
class _ChunkMark:
    """A closed chunk: where it ends in the file (its message indexes included), its
    messages per channel id and their time span."""

    end: int
    counts: dict[int, int]
    start_ns: int
    end_ns: int


class _NamedMcapWriter(McapWriter):
    """rosbags' MCAP storage (rosbags 0.11.9, pinned), writing to the file we name."""

    def __init__(self, file: Path, compression: CompressionMode) -> None:
        named = _FileName(file.parent)
        named.target = file
        super().__init__(named, compression)
        assert self.path == file
        try:
            self.bio.flush()  # the header is in the file before any chunk
        except OSError:
            with suppress(OSError):
                self.bio.close()
            raise
        self.header_end = self.kept_end = self.bio.tell()
        self.marks: list[_ChunkMark] = []  # one per entry of ``chunks`` (chunk indexes)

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
        """rosbags' ``close_chunk`` (0.11.9), the same bytes but for the chunk's CRC (rosbags
        writes 0, "not computed"), with each channel's message index packed in one call
        instead of two calls per message (a third of the write cost per message on the
        batch path)."""
        pending = self.chunk
        records = pending.bio.getvalue()
        rec = BytesIO()
        write_uint64(rec, pending.message_start_time)
        write_uint64(rec, pending.message_end_time)
        write_uint64(rec, pending.bio.tell())
        write_uint32(rec, zlib.crc32(records))
        compressed = self.compressor(records)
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
        counts = {cid: len(msgs) for cid, msgs in pending.msgs.items()}
        self.marks.append(
            _ChunkMark(
                self.bio.tell(), counts, pending.message_start_time, pending.message_end_time
            )
        )
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))

    def keep_complete_chunks(self) -> int:
        """After a failed write: close the file, cut it after the last chunk that reached
        it whole with its message indexes (freeing the space of a partial one) and make
        this writer describe only what is kept, ready to write the summary there; the
        file's new size.

        The file is stat'ed, not trusted to :meth:`tell`: what the failed buffered write
        held never reached it."""
        with suppress(OSError):
            self.bio.close()  # flushing its buffer fails again; the data is dropped
        size = self.path.stat().st_size
        kept = [mark for mark in self.marks if mark.end <= size]  # file order: a prefix
        end = kept[-1].end if kept else self.header_end
        self.marks, self.chunks = kept, self.chunks[: len(kept)]
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
        stats = dict.fromkeys(self.channel_stats, 0)
        for mark in kept:
            for cid, count in mark.counts.items():
                stats[cid] += count
        self.channel_stats = stats
        timed = [mark for mark in kept if any(mark.counts.values())]
        self.message_start_time = min((m.start_ns for m in timed), default=2**63 - 1)
        self.message_end_time = max((m.end_ns for m in timed), default=0)
        os.truncate(self.path, end)
        self.kept_end = end
        self.bio = self.path.open("ab")  # at the end: where the summary goes
        return end

    def end_without_summary(self, end: int) -> bool:
        """Cut the file at ``end`` (after its last complete chunk) and end it with DataEnd
        and a footer pointing to no summary; False if even that did not fit (the file then
        ends at ``end``, without footer: ``bag reindex`` completes it)."""
        with suppress(OSError):
            self.bio.close()
        try:
            os.truncate(self.path, end)
            with self.path.open("ab") as file:
                file.write(_END_WITHOUT_SUMMARY)
        except OSError:
            with suppress(OSError):
                os.truncate(self.path, end)
            return False
        return True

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
        self.named: _NamedMcapWriter | _NamedSqlite3Writer | None = None
        # sqlite3: counts and time span at the last commit (what a failed write keeps)
        self.committed: tuple[dict[int, int], int, int] = ({}, 2**63 - 1, 0)

    def open(self) -> None:
        self.file.parent.mkdir(parents=True, exist_ok=True)
        if self.file.exists():
            raise WriterError(f"{self.file} exists already, not overwriting.")
        cls = _NamedMcapWriter if self.storage_plugin == StoragePlugin.MCAP else _NamedSqlite3Writer
        try:
            self.named = cls(self.file, self.compression_mode)
        except FileExistsError:
            raise WriterError(f"{self.file} exists already, not overwriting.") from None
        except BaseException:
            with suppress(OSError):
                self.file.unlink()  # ours, and without a message
            raise
        self.storage = self.named

    def add_topic(self, topic: str, msgtype: str, store: Typestore) -> Connection:
        connection = self.add_connection(topic, msgtype, typestore=store)
        if isinstance(self.named, _NamedSqlite3Writer):
            self.commit()  # a failed write later rolls back to a database that has the topic
        return connection

    def commit(self) -> None:
        """sqlite3: commit what was written; a failed write later keeps it."""
        assert isinstance(self.named, _NamedSqlite3Writer)
        self.named.conn.commit()
        self.committed = (dict(self.counts), self.min_timestamp, self.max_timestamp)

    def close_and_describe(self) -> metadata.FileMeta:
        self.close()
        doc = yaml.safe_load(self.metapath.read_text("utf8"))
        self.metapath.unlink()
        return metadata.from_rosbags(self.file, doc)

    def keep_whole(self) -> metadata.FileMeta:
        """After a failed write: keep only what reached the file whole (MCAP: cut it after
        its last complete chunk; sqlite3: roll back to the last commit); its description.
        :meth:`end_after_failure` then closes it."""
        named = self.named
        if self.storage is None:  # rosbags closed it whole: only our side file failed
            return self.describe()
        if isinstance(named, _NamedMcapWriter):
            named.keep_complete_chunks()
            self.counts = dict(named.channel_stats)
            self.min_timestamp = named.message_start_time
            self.max_timestamp = named.message_end_time
        else:
            assert isinstance(named, _NamedSqlite3Writer)
            with suppress(sqlite3.Error):
                named.conn.rollback()
            counts, self.min_timestamp, self.max_timestamp = self.committed
            self.counts = {cid: counts.get(cid, 0) for cid in self.counts}
        return self.describe()

    def end_after_failure(self) -> Ending:
        """Close the file :meth:`keep_whole` cut back: MCAP: its summary and footer, else
        an end without summary; sqlite3: its metadata row, else just closed. How it ends."""
        named = self.named
        ending = Ending.SUMMARY
        if self.storage is not None:
            try:
                self.close()  # the summary / the metadata row, then our side file
            except _WRITE_ERRORS:
                if self.storage is not None:  # the summary did not fit
                    if isinstance(named, _NamedMcapWriter):
                        ended = named.end_without_summary(named.kept_end)
                        ending = Ending.NO_SUMMARY if ended else Ending.NO_FOOTER
                    else:
                        assert isinstance(named, _NamedSqlite3Writer)
                        with suppress(sqlite3.Error):
                            named.conn.rollback()
                        with suppress(sqlite3.Error):
                            named.conn.close()
                    self.storage = None
        for side in (self.metapath, self.metapath.with_suffix(".yaml.tmp")):
            with suppress(OSError):
                side.unlink()
        return ending

    def describe(self) -> metadata.FileMeta:
        """The file as its counts say (what :meth:`close_and_describe` reads back)."""
        topics = [
            metadata.TopicMeta(
                c.topic,
                c.msgtype,
                self.counts[c.id],
                cast(ConnectionExtRosbag2, c.ext).serialization_format,
                [],  # offered QoS profiles: BagWriter adds its topics without any
                c.digest,
            )
            for c in self.connections
        ]
        start = self.min_timestamp
        return metadata.FileMeta(
            self.file, start, start + max(0, self.max_timestamp - start), topics
        )


class BagWriter:
    """Writes already-serialized (CDR) messages; ``metadata.yaml`` appears on close.

    ``max_duration_ns`` / ``max_size_bytes`` split the bag into ``NAME_0``, ``NAME_1`` ...
    files (a file is closed before the message that would make it longer than
    ``max_duration_ns`` of bag time or larger than ``max_size_bytes``); without them the one
    file is ``NAME.mcap`` / ``NAME.db3``. ``flush_interval_s`` bounds how long written
    messages wait in memory (MCAP chunks, a sqlite3 transaction) before they reach the file.

    An existing ``path`` is refused, unless ``overwrite`` and it is a bag directory: that
    is removed once the new bag has started (:func:`new_bag_directory`). A write that fails
    with an OS or sqlite3 error closes the bag holding what reached its files whole and
    raises :class:`BagWriteError` (then again on every later call).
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
        overwrite: bool = False,
    ) -> None:
        self.path = Path(path)
        check_output(self.path, overwrite)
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
        self.overwrite = overwrite
        self.failure: BagWriteError | None = None
        self._reserve: Path | None = None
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
        """Open the next file (an OS or sqlite3 error leaves no file behind)."""
        writer = _FileWriter(self._next_file(), self.storage, self.compress)
        try:
            writer.open()
        except WriterError as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        self._file = writer
        self._file_start_ns = None
        self._file_payload = 0
        self._connections = {
            topic: writer.add_topic(topic, msgtype, self._typestore)
            for topic, msgtype in self._types.items()
        }

    def _finish_file(self) -> None:
        if self._file is None:
            return
        # the file stays ours until it is closed: a failure closes it keeping what it holds
        self.closed_files.append(self._file.close_and_describe())
        self._file = None
        metadata.write(self.path, self.closed_files, self.storage.value)

    def open(self) -> BagWriter:
        with new_bag_directory(self.path, self.overwrite):
            try:
                self._start_file()
            except _WRITE_ERRORS as exc:
                raise BagError(f"cannot create bag {self.path}: {exc}") from None
        self._reserve = _reserve_space(self.path / RESERVE_FILE)
        self._open = True
        return self

    def _free_reserve(self) -> None:
        if self._reserve is not None:
            with suppress(OSError):
                self._reserve.unlink()
            self._reserve = None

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
        if self.failure is not None:
            raise self.failure
        if msgtype not in self._typestore.fielddefs:
            raise BagError(
                f"topic {topic}: message type {msgtype!r} is unknown to the ROS 2 Jazzy "
                "typestore; cannot record it"
            )
        self._types[topic] = msgtype
        self.counts[topic] = 0
        if self._file is not None:
            try:
                self._connections[topic] = self._file.add_topic(topic, msgtype, self._typestore)
            except _WRITE_ERRORS as exc:
                raise self._stop(exc) from exc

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
        if self.failure is not None:
            raise self.failure
        timestamp_ns = int(timestamp_ns)
        try:
            if self.split and self._should_split(timestamp_ns):
                self._finish_file()
                self._start_file()
            assert self._file is not None
            self._file.write(self._connections[topic], timestamp_ns, data)
        except _WRITE_ERRORS as exc:
            raise self._stop(exc) from exc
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
        if self.failure is not None:
            raise self.failure
        try:
            self._write_topic(topic, stamps, datas, close_full=True)
        except _WRITE_ERRORS as exc:
            raise self._stop(exc) from exc
        if self.flush_interval_s is not None:
            self.tick()

    def write_pass(self, batches: Sequence[tuple[str, Sequence[int], Sequence[bytes]]]) -> None:
        """Write one pass of a recorder, a batch per topic, as :meth:`write_batch` each,
        except that a full MCAP chunk (> 1 MiB) is closed only after the whole pass: the
        file then only ever holds whole passes, so one cut short by SIGKILL has every topic
        up to about the same moment (a chunk may grow past 1 MiB by one pass)."""
        if self.failure is not None:
            raise self.failure
        try:
            for topic, stamps, datas in batches:
                self._write_topic(topic, stamps, datas, close_full=False)
            storage = None if self._file is None else self._file.storage
            if isinstance(storage, _NamedMcapWriter) and storage.chunk.bio.tell() > _CHUNK_BYTES:
                storage.close_chunk()
        except _WRITE_ERRORS as exc:
            raise self._stop(exc) from exc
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
        """Write the pending MCAP chunk to the file now (sqlite3: commit)."""
        if self._file is None:
            return
        try:
            if isinstance(self._file.storage, _NamedMcapWriter):
                self._file.storage.flush()
            else:
                self._file.commit()
        except _WRITE_ERRORS as exc:
            raise self._stop(exc) from exc

    def close(self) -> None:
        if self._open:
            self._open = False
            try:
                self._finish_file()
            except _WRITE_ERRORS as exc:
                raise self._stop(exc) from exc
            self._free_reserve()

    def _stop(self, exc: OSError | sqlite3.Error) -> BagWriteError:
        """Close the bag after a failed write, keeping what reached its files whole, with a
        ``metadata.yaml`` of exactly that; the error saying so (raised again on later
        calls)."""
        written = sum(self.counts.values())
        current, self._file = self._file, None
        self._open = False
        self._free_reserve()  # room for what follows on a full disk
        where: Path = self.path
        notes = ""
        cut_back = True
        if current is not None:
            where = current.file
            try:
                self.closed_files.append(current.keep_whole())
            except OSError as cut_exc:  # cannot even stat or cut it: counts as written
                self.closed_files.append(current.describe())
                notes += f"; {where.name} could not be cut back ({cut_exc})"
                cut_back = False
        elif isinstance(exc, OSError) and exc.filename:
            where = Path(exc.filename)
        self.counts = dict.fromkeys(self.counts, 0)
        for described in self.closed_files:
            for topic in described.topics:
                self.counts[topic.name] = self.counts.get(topic.name, 0) + topic.count
        kept = sum(self.counts.values())
        reindex = not cut_back
        # metadata.yaml before the summary: a summary may take the last free space, and a
        # file without summary still reads
        try:
            metadata.write(self.path, self.closed_files, self.storage.value)
        except OSError as meta_exc:
            with suppress(OSError):
                (self.path / f"{metadata.METADATA_FILE}.tmp").unlink()
            notes += f"; {metadata.METADATA_FILE} could not be written ({meta_exc})"
            reindex = True
        if current is not None and cut_back:
            ending = current.end_after_failure()
            if ending == Ending.NO_SUMMARY:
                notes += f"; {where.name} ends without a summary (readers scan it)"
            elif ending == Ending.NO_FOOTER:
                notes += f"; {where.name} ends without a footer"
                reindex = True
        self.failure = BagWriteError(
            _failure_message(
                self.path, where, exc, kept, written, self.closed_files, notes, reindex
            ),
            kept,
            written,
        )
        return self.failure


def _reserve_space(path: Path) -> Path | None:
    """``path``, a file of RESERVE_BYTES allocated on the disk; None (best effort) if the
    disk, or a file size limit, does not leave even that."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            os.posix_fallocate(fd, 0, RESERVE_BYTES)
        finally:
            os.close(fd)
    except OSError:
        with suppress(OSError):
            path.unlink()
        return None
    return path


def no_space(exc: BaseException) -> bool:
    """Whether a write failed for want of space (a full disk or quota, a file size limit)."""
    if isinstance(exc, OSError):
        return exc.errno in NO_SPACE_ERRNOS
    return isinstance(exc, sqlite3.Error) and getattr(exc, "sqlite_errorname", "") == "SQLITE_FULL"


def _failure_message(
    bag: Path,
    where: Path,
    exc: OSError | sqlite3.Error,
    kept: int,
    written: int,
    files: list[metadata.FileMeta],
    notes: str,
    reindex: bool,
) -> str:
    """One line: the bag, the file, the OS error, what the bag holds, what to do."""
    if isinstance(exc, OSError):
        error = str(exc) if exc.filename is None else f"[Errno {exc.errno}] {exc.strerror}"
    else:
        error = f"sqlite3: {exc} ({getattr(exc, 'sqlite_errorname', 'error')})"
    what = "no space left writing" if no_space(exc) else "cannot write"
    timed = [f for f in files if f.message_count > 0]
    span = ""
    if timed:
        start = min(f.start_ns for f in timed) * 1e-9
        end = max(f.end_ns for f in timed) * 1e-9
        span = f" (bag time {start:.3f} to {end:.3f} s, {end - start:.3f} s)"
    lost = written - kept
    cut = f"; the last {lost} did not reach the file whole and are lost" if lost > 0 else ""
    if reindex:
        todo = f"; once space is free run `vib-twin bag reindex {bag}`"
    elif no_space(exc):
        todo = "; free space (or write elsewhere) and run again"
    else:
        todo = ""
    return (
        f"bag {bag}: {what} {where} ({error}): writing stopped; the bag holds {kept} of the "
        f"{written} messages written{span}{cut}{notes}{todo}"
    )
