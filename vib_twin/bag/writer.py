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

import sys
import time
from enum import StrEnum
from pathlib import Path, PosixPath
from types import TracebackType
from typing import Any

import yaml
from rosbags.interfaces import Connection
from rosbags.rosbag2 import (
    CompressionFormat,
    CompressionMode,
    StoragePlugin,
    Writer,
    WriterError,
)
from rosbags.rosbag2.storage_mcap import McapWriter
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
        if self._file_start_ns is None:
            return False
        if self.max_duration_ns is not None:
            if timestamp_ns - self._file_start_ns >= self.max_duration_ns:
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
