"""The one bag writer: rosbag2 bags (MCAP by default, or sqlite3), pinned to ROS 2 Jazzy types.

Every bag vib_twin writes goes through :class:`BagWriter`: ``vib-twin simulate``
(:func:`vib_twin.bag.run_writer.write_run`), the recorder (``write_pass`` through
:mod:`vib_twin.bag.cache`) and ``bag reindex``. Its storage back-ends sit behind one small
protocol, :class:`StorageFile`, one class per storage (:data:`STORAGES`): MCAP through the
one framing module (:class:`~vib_twin.bag.mcap_file.McapFile`), sqlite3 through rosbags'
``Sqlite3Writer``.

A bag may be split into several files, like rosbag2 (``--max-bag-duration`` /
``--max-bag-size``): ``NAME_0.mcap``, ``NAME_1.mcap`` ... in the one bag directory and one
``metadata.yaml`` listing them all, rewritten at every split. MCAP chunks are closed and
flushed to the operating system at least every ``flush_interval_s`` (the recorder: 0.5 s;
sqlite3 commits then), so a writer killed with SIGKILL leaves at most that much data
unwritten; ``vib-twin bag reindex`` recovers the rest.

One failure path for every caller. A write that fails (no space left, an I/O error) stops
the writer and closes the bag with what reached its files whole: an MCAP file is cut back
after its last complete chunk (with its message indexes; that frees the space of the partial
one) and given its summary and footer, or, if even the summary does not fit, a DataEnd record
and a footer without summary (the MCAP spec allows it; rosbags and the ``mcap`` reader then
scan the chunks); a sqlite3 file is rolled back to its last commit. ``metadata.yaml`` then
lists exactly the messages kept (written before the summary, which may take the last free
space), and the :class:`~vib_twin.bag.errors.BagWriteError` says in one line what was kept
and what to do. While a bag is open, a hidden ``.space_reserve`` file (64 KiB) holds disk
space for that; it is freed then and on close (a SIGKILLed writer leaves it behind). Any
other exception or a signal while the bag is open (``close(error)``, or leaving the ``with``
block by it) closes the bag with everything written so far, and ``metadata.yaml``'s
``custom_data`` marks it cut short (:data:`~vib_twin.bag.metadata.CUT_SHORT`, the failed
write's bags too): never a partial bag that looks complete.

An existing output path is refused unless ``overwrite``; even then only a bag directory is
replaced (see :func:`not_a_bag`), and the old bag is removed only once the new one started.
"""

from __future__ import annotations

import errno
import math
import os
import re
import shutil
import signal
import sqlite3
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from enum import StrEnum
from pathlib import Path
from types import TracebackType
from typing import Protocol

import numpy as np
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from vib_twin.bag import metadata
from vib_twin.bag.errors import BagError, BagWriteError
from vib_twin.bag.mcap_file import McapFile, RowRecords
from vib_twin.bag.mcap_format import CHUNK_SIZE, MESSAGE_HEAD
from vib_twin.output_path import check_directory
from vib_twin.runs import TopicBatch
from vib_twin.stopping import STOP, Stopped

# Jazzy, not rosbags' LATEST (Kilted), so type hashes match what Jazzy nodes offer.
TYPESTORE_NAME = Stores.ROS2_JAZZY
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
# The shortest split a user may ask for (--max-duration, --max-size of `vib-twin simulate`
# and the recorder): shorter ones make a file per sample or per message (--max-duration
# 0.0001 of a 1 kHz run: 2,001 files, hundreds of times slower). A second is never below a
# sample period either: the schemas bound every twin's to 0.1 s at most (rate_hz >= 10 Hz,
# control_period <= 0.1 s). A file holds at least one MCAP chunk (CHUNK_SIZE, 1 MiB), the
# writer's unit of compression, CRC and flushing: below that a file is mostly its own
# header, schemas, summary and footer (rosbag2 has a minimum too, 84 KiB for sqlite3).
MIN_SPLIT_S = 1.0
MIN_SPLIT_BYTES = CHUNK_SIZE
_LONGEST_SPLIT_NS = 2**62  # beyond any stamp (146 years): one file; keeps stamp sums in int64


def split_duration_ns(option: str, seconds: float | None) -> int | None:
    """``seconds`` of bag time per file in whole nanoseconds (None: one file); BagError
    naming ``option`` if it is not a number of seconds >= MIN_SPLIT_S."""
    if seconds is None:
        return None
    if not (math.isfinite(seconds) and seconds >= MIN_SPLIT_S):  # NaN fails both
        raise BagError(
            f"{option} {seconds!r}: a bag file spans at least {MIN_SPLIT_S:g} s of bag time "
            f"(shorter splits make a file per sample); valid: a number of seconds >= "
            f"{MIN_SPLIT_S:g}, or no {option} for one file"
        )
    return round(min(seconds * 1e9, _LONGEST_SPLIT_NS))


def split_size(option: str, size: int | None) -> int | None:
    """``size`` bytes per file (None: one file); BagError naming ``option`` below
    MIN_SPLIT_BYTES."""
    if size is not None and size < MIN_SPLIT_BYTES:
        raise BagError(
            f"{option} {size!r}: a bag file holds at least {MIN_SPLIT_BYTES} bytes (1 MiB, "
            f"one MCAP chunk); valid: an integer >= {MIN_SPLIT_BYTES}, or no {option} for "
            "one file"
        )
    return size


def typestore() -> Typestore:
    return get_typestore(TYPESTORE_NAME)


class Storage(StrEnum):
    MCAP = "mcap"
    SQLITE3 = "sqlite3"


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
    bag directory (:func:`not_a_bag`), or where no directory can be made (/proc, a file as
    parent, no permission: :func:`vib_twin.output_path.check_directory`)."""
    path = Path(path)
    if not (path.exists() or path.is_symlink()):
        check_directory(path, "output bag")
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


class StorageFile(Protocol):
    """One storage file of a bag, as :class:`BagWriter` writes it (one class per storage).

    Every call but the constructor may raise ``OSError`` / ``sqlite3.Error``; the writer
    then calls :meth:`keep_complete_chunks` and :meth:`end_after_failure`."""

    path: Path
    counts: dict[int, int]  # messages per channel id
    start_ns: int  # earliest and latest log time (only meaningful once it has messages)
    end_ns: int

    @property
    def size(self) -> int:
        """Bytes the file holds (or will, once its pending chunk is written)."""

    def add_channel(self, topic: str, msgtype: str, qos: list[metadata.QosProfile]) -> int: ...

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
        """Write messages from ``start`` until a split limit (see ``McapFile.write_topic``);
        the index after the last one written."""

    def close_chunk_if_full(self) -> None: ...

    def flush(self) -> None:
        """Hand what was written to the OS (MCAP: close the pending chunk; sqlite3: commit)."""

    def describe(self) -> metadata.FileMeta:
        """The file as its counts say, for ``metadata.yaml``."""

    def close(self, custom_data: dict[str, str] | None) -> metadata.FileMeta: ...

    def keep_complete_chunks(self) -> metadata.FileMeta:
        """After a failed write: keep only what reached the file whole; its description."""

    def end_after_failure(self, custom_data: dict[str, str] | None) -> bool | None:
        """Close the file cut back: True complete, False without summary, None unended."""

    def abort(self) -> None: ...


class Sqlite3File(Sqlite3Writer):
    """rosbags' sqlite3 storage for one file we name, usable from the recorder's writer
    thread while the main thread adds topics (under the cache's lock)."""

    def __init__(self, path: Path, store: Typestore, compress: bool = False) -> None:
        # not rosbags' __init__: it names the file after its directory
        self.path = Path(path)
        self.conn = sqlite3.connect(f"file:{self.path}", uri=True, check_same_thread=False)
        try:
            self.conn.executescript(self.SQLITE_SCHEMA)
        except sqlite3.Error:
            self.conn.close()
            raise
        self.cursor = self.conn.cursor()
        self._typestore = store
        self.channels: list[metadata.TopicMeta] = []  # topic id - 1
        self._types: set[str] = set()
        self.counts: dict[int, int] = {}
        self.start_ns, self.end_ns = 2**63 - 1, 0
        self._payload = self._committed_payload = 0
        # counts and time span at the last commit: what a failed write keeps
        self._committed: tuple[dict[int, int], int, int] = ({}, self.start_ns, 0)

    @property
    def size(self) -> int:
        return self._payload

    def add_channel(self, topic: str, msgtype: str, qos: list[metadata.QosProfile]) -> int:
        digest = self._typestore.hash_rihs01(msgtype)
        if msgtype not in self._types:
            encoding, text = metadata.message_definition(self._typestore, msgtype)
            self.cursor.execute(
                "INSERT INTO message_definitions (topic_type, encoding, "
                "encoded_message_definition, type_description_hash) VALUES(?, ?, ?, ?)",
                (msgtype, encoding, text, digest),
            )
            self._types.add(msgtype)
        channel_id = len(self.channels) + 1
        self.cursor.execute(
            "INSERT INTO topics VALUES(?, ?, ?, ?, ?, ?)",
            (channel_id, topic, msgtype, "cdr", metadata.qos_text(qos), digest),
        )
        self.channels.append(metadata.TopicMeta(topic, msgtype, 0, "cdr", qos, digest))
        self.counts[channel_id] = 0
        self.flush()  # a failed write later rolls back to a database that has the topic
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
        lo, hi, span = self.start_ns, self.end_ns, max_duration_ns
        size = self._payload
        k, end = start, len(stamps)
        while k < end:
            stamp = stamps[k]
            if k > start:
                if max_size is not None and size >= max_size:
                    break
                if span is not None and (stamp - lo >= span or hi - stamp >= span):
                    break
            lo, hi = min(lo, stamp), max(hi, stamp)
            size += len(datas[k]) + MESSAGE_HEAD.size  # as an MCAP message record (the size rule)
            k += 1
        self.cursor.executemany(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)",
            ((channel_id, stamps[i], datas[i]) for i in range(start, k)),
        )
        self._payload = size
        self.counts[channel_id] += k - start
        self.start_ns, self.end_ns = lo, hi
        if close_full:
            self.close_chunk_if_full()
        return k

    def close_chunk_if_full(self) -> None:
        """Commit once an MCAP chunk's worth is uncommitted: a failed write keeps the rest."""
        if self._payload - self._committed_payload >= CHUNK_SIZE:
            self.flush()

    def flush(self) -> None:
        self.conn.commit()
        self._committed = (dict(self.counts), self.start_ns, self.end_ns)
        self._committed_payload = self._payload

    def describe(self) -> metadata.FileMeta:
        return metadata.file_meta(self.path, self.channels, self.counts, self.start_ns, self.end_ns)

    def close(self, custom_data: dict[str, str] | None) -> metadata.FileMeta:  # type: ignore[override]
        meta = self.describe()
        super().close(metadata.VERSION, metadata.in_file(meta, Storage.SQLITE3.value, custom_data))
        return meta

    def keep_complete_chunks(self) -> metadata.FileMeta:
        with suppress(sqlite3.Error):
            self.conn.rollback()
        counts, self.start_ns, self.end_ns = self._committed
        self.counts = {cid: counts.get(cid, 0) for cid in self.counts}
        return self.describe()

    def end_after_failure(self, custom_data: dict[str, str] | None) -> bool | None:
        try:
            self.close(custom_data)  # its metadata row
        except sqlite3.Error:
            self.abort()  # what was committed reads without the metadata row
        return True

    def abort(self) -> None:
        with suppress(sqlite3.Error):
            super().abort()


STORAGES: dict[Storage, Callable[[Path, Typestore, bool], StorageFile]] = {
    Storage.MCAP: McapFile,
    Storage.SQLITE3: Sqlite3File,
}


class BagWriter:
    """Writes already-serialized (CDR) messages; ``metadata.yaml`` appears on close.

    ``max_duration_ns`` / ``max_size_bytes`` split the bag into ``NAME_0``, ``NAME_1`` ...
    files (a file is closed before the message that would make it longer than
    ``max_duration_ns`` of bag time or larger than ``max_size_bytes``); without them the one
    file is ``NAME.mcap`` / ``NAME.db3``. ``flush_interval_s`` bounds how long written
    messages wait in memory (MCAP chunks, a sqlite3 transaction) before they reach the file.
    ``overwrite`` and what a failed write does: see the module.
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
        self.overwrite = overwrite
        self._typestore = typestore()
        self._topics: dict[str, tuple[str, list[metadata.QosProfile]]] = {}  # added order
        self._channels: dict[str, int] = {}  # topic -> channel id in the current file
        self._rows: dict[tuple[object, ...], RowRecords] = {}  # by channels and layouts
        self._file: StorageFile | None = None
        self._file_messages = 0
        self._last_flush = time.monotonic()
        self.closed_files: list[metadata.FileMeta] = []
        self.counts: dict[str, int] = {}
        self.failure: BagWriteError | None = None
        self.cut_short = ""  # why the bag ends before its run did ('' if it does not)
        self._reserve: Path | None = None
        self._open = False

    @property
    def files(self) -> list[Path]:
        done = [f.path for f in self.closed_files]
        return done + ([self._file.path] if self._file is not None else [])

    def _next_file(self) -> Path:
        name, extension = self.path.name, EXTENSIONS[self.storage]
        if not self.split:
            return self.path / f"{name}{extension}"
        return self.path / f"{name}_{len(self.closed_files)}{extension}"

    def _start_file(self) -> None:
        """Open the next file (an OS or sqlite3 error leaves no file behind)."""
        path = self._next_file()
        try:
            file = STORAGES[self.storage](path, self._typestore, self.compress)
        except FileExistsError:
            raise BagError(f"cannot create bag {self.path}: {path} exists already") from None
        except BaseException:
            with suppress(OSError):
                path.unlink()  # ours, and without a message
            raise
        self._file = file
        self._file_messages = 0
        self._channels = {
            topic: file.add_channel(topic, msgtype, qos)
            for topic, (msgtype, qos) in self._topics.items()
        }

    def _custom_data(self) -> dict[str, str] | None:
        return {metadata.CUT_SHORT: self.cut_short} if self.cut_short else None

    def _finish_file(self) -> None:
        if self._file is None:
            return
        # the file stays ours until it is closed: a failure closes it keeping what it holds
        self.closed_files.append(self._file.close(self._custom_data()))
        self._file = None
        metadata.write(self.path, self.closed_files, self.storage.value, self._custom_data())

    def open(self) -> BagWriter:
        with STOP.held():  # a signal comes once the bag is open, for close to end it
            with new_bag_directory(self.path, self.overwrite):
                try:
                    self._start_file()
                except _WRITE_ERRORS as exc:
                    raise BagError(f"cannot create bag {self.path}: {exc}") from None
            self._reserve = _reserve_space(self.path / RESERVE_FILE)
            self._open = True
        return self

    def __enter__(self) -> BagWriter:
        try:
            return self.open()
        except BaseException as exc:  # a signal as it opened: __exit__ would not run
            self.close(exc)
            raise

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(exc)

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[metadata.QosProfile] = ()) -> None:
        """Add ``topic`` (once; later calls are no-ops) with the QoS profiles its
        publishers offer (``metadata.qos_profile``), recorded in ``metadata.yaml``."""
        if topic in self._topics:
            return
        with self._writing():
            if msgtype not in self._typestore.fielddefs:
                raise BagError(
                    f"topic {topic}: message type {msgtype!r} is unknown to the ROS 2 Jazzy "
                    "typestore; cannot record it"
                )
            self._topics[topic] = (msgtype, list(qos))
            self.counts[topic] = 0
            if self._file is not None:
                self._channels[topic] = self._file.add_channel(topic, msgtype, list(qos))

    @contextmanager
    def _writing(self) -> Iterator[None]:
        """Around every write to the files: one that fails stops the bag (:meth:`_stop`);
        a stopped bag refuses more with the same error."""
        if self.failure is not None:
            raise self.failure
        with STOP.held():  # a signal waits until the files and the counts agree
            try:
                yield
            except _WRITE_ERRORS as exc:
                raise self._stop(exc) from exc

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    def _should_split(self, stamp_ns: int) -> bool:
        """Whether the message must open a new file: the current one has messages, and
        this one would stretch them over ``max_duration_ns`` (from the earliest to the
        latest stamp, whatever order they come in: the recorder writes topic by topic) or
        the file has ``max_size_bytes`` already."""
        file = self._file
        if not self._file_messages or file is None:
            return False
        if self.max_duration_ns is not None:
            lo, hi = min(file.start_ns, stamp_ns), max(file.end_ns, stamp_ns)
            if hi - lo >= self.max_duration_ns:
                return True
        return self.max_size_bytes is not None and file.size >= self.max_size_bytes

    def _next_file_if_due(self, stamp_ns: int) -> StorageFile:
        if self.split and self._should_split(stamp_ns):
            self._finish_file()
            self._start_file()
        assert self._file is not None
        return self._file

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        self.write_pass([(topic, [int(timestamp_ns)], [bytes(data)])], whole_pass=False)

    def write_pass(
        self, batches: Sequence[tuple[str, Sequence[int], Sequence[bytes]]], whole_pass: bool = True
    ) -> None:
        """Write one pass of a recorder, a batch per topic, except that a full MCAP chunk
        is closed only after the whole pass: the file then only ever holds whole passes,
        so one cut short by SIGKILL has every topic up to about the same moment (a chunk
        may grow past its size by one pass). Not ``whole_pass``: the batches are written
        as :meth:`write` would write their messages one by one (the same bytes)."""
        with self._writing():
            for topic, stamps, datas in batches:
                self._write_topic(topic, stamps, datas, close_full=not whole_pass)
            if whole_pass and self._file is not None:
                self._file.close_chunk_if_full()
        self.tick()

    def _write_topic(
        self, topic: str, stamps: Sequence[int], datas: Sequence[bytes], close_full: bool
    ) -> None:
        end = len(stamps)
        if len(datas) != end:
            raise BagError(f"topic {topic}: {end} stamps for {len(datas)} messages")
        k = 0
        while k < end:
            file = self._next_file_if_due(int(stamps[k]))
            done = file.write_topic(
                self._channels[topic],
                stamps,
                datas,
                k,
                self.max_duration_ns,
                self.max_size_bytes,
                close_full,
            )
            self._file_messages += done - k
            self.counts[topic] += done - k
            k = done

    def write_rows(self, batches: Sequence[TopicBatch]) -> None:
        """Write a stretch of an offline run, a batch per topic (stamps non-decreasing).
        Where the topics share their stamps (the cab, the table) and the storage is MCAP
        without a size limit, the messages go as rows of records (each row every topic's
        message at one stamp), cut into the files the writer's rule makes; else topic by
        topic, as :meth:`write_pass`."""
        with self._writing():
            if (
                isinstance(self._file, McapFile)
                and self.max_size_bytes is None
                and _shared(batches)
            ):
                self._write_shared(batches)
            else:  # topic by topic, a second of bag time at a time: the topics reach the
                # file in step, so a file cut by a failed write holds each up to one instant
                for window in _by_second(batches):
                    for batch in window:
                        stamps = batch.stamp_ns.tolist()
                        self._write_topic(batch.topic, stamps, batch.datas(), close_full=True)
        self.tick()

    def _write_shared(self, batches: Sequence[TopicBatch]) -> None:
        stamps = batches[0].stamp_ns
        n, k = len(stamps), 0
        while k < n:
            file = self._next_file_if_due(int(stamps[k]))
            assert isinstance(file, McapFile)
            ids = [self._channels[b.topic] for b in batches]
            shape = RowRecords.key(ids, batches)
            records = self._rows.get(shape)
            if records is None:  # once per file and set of topics: a dtype and a buffer
                records = self._rows[shape] = RowRecords(ids, batches)
            stop = n
            if self.max_duration_ns is not None:
                lo = min(file.start_ns, int(stamps[k])) if self._file_messages else int(stamps[k])
                limit = int(np.searchsorted(stamps, lo + self.max_duration_ns, side="left"))
                stop = max(k + 1, min(n, limit))
            while k < stop:  # one chunk's rows at a time through one buffer (stays in cache)
                take = min(stop - k, file.rows_to_fill_chunk(records.row_size))
                file.write_block(records.block(batches, stamps, k, k + take))
                self._file_messages += take * len(batches)
                for batch in batches:
                    self.counts[batch.topic] += take
                k += take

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
        if self._file is not None:
            with self._writing():
                self._file.flush()

    def close(self, error: BaseException | None = None) -> None:
        """Close the bag. ``error``: the exception (or signal) that ends the writing early,
        if any: the bag is then closed with everything written so far and marked cut
        short, and a note on ``error`` says so (after a :class:`BagWriteError` the bag is
        closed already)."""
        if not self._open:
            return
        if error is not None and not isinstance(error, BagWriteError):
            self.cut_short = _why_stopped(error)
        self._open = False
        # the last file and metadata.yaml whatever signal comes (raised after a whole close)
        with STOP.held(raise_after=error is None):
            try:
                self._finish_file()
            except _WRITE_ERRORS as exc:
                raise self._stop(exc) from exc
            finally:
                self._free_reserve()
        if self.cut_short and error is not None:
            error.add_note(self._cut_short_line())

    def _cut_short_line(self) -> str:
        kept = sum(self.counts.values())
        return (
            f"bag {self.path}: cut short ({self.cut_short}): it holds the {kept} messages "
            f"written{_span(self.closed_files)}, and its {metadata.METADATA_FILE} says so"
        )

    def _free_reserve(self) -> None:
        if self._reserve is not None:
            with suppress(OSError):
                self._reserve.unlink()
            self._reserve = None

    def _stop(self, exc: OSError | sqlite3.Error) -> BagWriteError:
        """Close the bag after a failed write, keeping what reached its files whole, with a
        ``metadata.yaml`` of exactly that; the error saying so (raised again on later
        calls)."""
        current, self._file = self._file, None
        # every message handed to the writer (the current file counts one it was writing)
        written = sum(f.message_count for f in self.closed_files)
        written += sum(current.counts.values()) if current is not None else 0
        written = max(written, sum(self.counts.values()))
        self._open = False
        self._free_reserve()  # room for what follows on a full disk
        where: Path = self.path
        notes = ""
        cut_back = True
        if current is not None:
            where = current.path
            try:
                self.closed_files.append(current.keep_complete_chunks())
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
        self.cut_short = f"{_what_failed(exc)} {where.name} ({_error_text(exc)})"
        # metadata.yaml before the summary: a summary may take the last free space, and a
        # file without summary still reads
        try:
            metadata.write(self.path, self.closed_files, self.storage.value, self._custom_data())
        except OSError as meta_exc:
            with suppress(OSError):
                (self.path / f"{metadata.METADATA_FILE}.tmp").unlink()
            notes += f"; {metadata.METADATA_FILE} could not be written ({meta_exc})"
            reindex = True
        if current is not None and cut_back:
            ending = current.end_after_failure(self._custom_data())
            if ending is False:
                notes += f"; {where.name} ends without a summary (readers scan it)"
            elif ending is None:
                notes += f"; {where.name} ends without a footer"
                reindex = True
        elif current is not None:
            current.abort()
        lost = written - kept
        cut = f"; the last {lost} did not reach the file whole and are lost" if lost > 0 else ""
        if reindex:
            todo = f"; once space is free run `vib-twin bag reindex {self.path}`"
        else:
            todo = "; free space (or write elsewhere) and run again" if no_space(exc) else ""
        self.failure = BagWriteError(  # one line: the bag, the file, the error, what it holds
            f"bag {self.path}: {_what_failed(exc)} {where} ({_error_text(exc)}): writing "
            f"stopped; the bag holds {kept} of the {written} messages written"
            f"{_span(self.closed_files)}{cut}{notes}{todo}",
            kept,
            written,
        )
        return self.failure


def _by_second(batches: Sequence[TopicBatch]) -> Iterator[list[TopicBatch]]:
    """The batches cut at each second of bag time from their earliest stamp, in order."""
    timed = [b for b in batches if len(b)]
    if not timed:
        return
    start = min(int(b.stamp_ns[0]) for b in timed)
    end = max(int(b.stamp_ns[-1]) for b in timed)
    for lo in range(start, end + 1, 1_000_000_000):
        window = []
        for batch in timed:
            first, stop = np.searchsorted(batch.stamp_ns, [lo, lo + 1_000_000_000])
            if stop > first:
                window.append(batch.part(int(first), int(stop)))
        yield window


def _shared(batches: Sequence[TopicBatch]) -> bool:
    """Whether the batches (two or more) share one array of stamps."""
    if len(batches) < 2:
        return False
    first = batches[0].stamp_ns
    return all(
        b.stamp_ns is first or (len(b.stamp_ns) == len(first) and np.array_equal(b.stamp_ns, first))
        for b in batches[1:]
    )


def _why_stopped(error: BaseException) -> str:
    signalled = error if isinstance(error, Stopped) else STOP.stopped()
    if signalled is not None:  # the signal, or an error it caused in a library call
        return signalled.why
    if isinstance(error, KeyboardInterrupt):
        return "interrupted (SIGINT)"
    if isinstance(error, SystemExit):
        code = error.code if isinstance(error.code, int) else 1
        if code > 128 and code - 128 in {s.value for s in signal.Signals}:
            return f"terminated ({signal.Signals(code - 128).name})"
        return f"stopped (exit status {error.code})"
    return f"{type(error).__name__}: {error}" if str(error) else type(error).__name__


def _span(files: list[metadata.FileMeta]) -> str:
    timed = [f for f in files if f.message_count > 0]
    if not timed:
        return ""
    start = min(f.start_ns for f in timed) * 1e-9
    end = max(f.end_ns for f in timed) * 1e-9
    return f" (bag time {start:.3f} to {end:.3f} s, {end - start:.3f} s)"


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


def _what_failed(exc: OSError | sqlite3.Error) -> str:
    return "no space left writing" if no_space(exc) else "cannot write"


def _error_text(exc: OSError | sqlite3.Error) -> str:
    if isinstance(exc, OSError):
        return str(exc) if exc.filename is None else f"[Errno {exc.errno}] {exc.strerror}"
    return f"sqlite3: {exc} ({getattr(exc, 'sqlite_errorname', 'error')})"
