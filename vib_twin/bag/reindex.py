"""``vib-twin bag reindex``: rebuild ``metadata.yaml`` and recover MCAP files cut short.

A writer killed with SIGKILL leaves an MCAP file without summary section and footer, maybe
with a truncated last chunk or record, and no (or a stale) ``metadata.yaml``. Each ``.mcap``
file of the bag is read record by record from the start (the one parser of the MCAP record
framing, :mod:`vib_twin.bag.mcap_format`, so a truncated end only ends the scan): every
complete message is kept, with its channel, schema, log time and serialized bytes; an
uncompressed chunk cut short still gives the complete messages in it, a zstd chunk cut
short what the decompressor can decode. A whole chunk that fails its CRC or does not
decompress is left out and named (the file's summary, if it has one, still gives the
channels it may have held). A damaged file is renamed ``*.mcap.damaged`` (never deleted)
and written again, valid and indexed, by the bag writer; intact files are kept as they are.
An sqlite3 file is described from its tables where its database is whole (SQLite's own
check); one that is not cannot be recovered here. A file that holds no complete message
(empty, not MCAP, cut inside its header; a damaged database) is set aside as ``*.damaged``
where other files hold messages, so that the bag lists those; where none does, nothing is
changed and the error says so. ``metadata.yaml`` is then written from the files' contents
(an old one is kept as ``metadata.yaml.bak``), marked cut short where a file was recovered.
One storage file given alone (not beside a ``metadata.yaml``) is recovered in place, and
no ``metadata.yaml`` is written for it.

:func:`survey` is the same scan without writing: what a reindex would keep of a file and
why it is not whole, for the reader's advice (:class:`vib_twin.bag.reader.Bag`).
"""

from __future__ import annotations

import io
import shutil
import sqlite3
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from itertools import chain
from pathlib import Path

import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap.summary import Summary

from vib_twin.bag import metadata
from vib_twin.bag.chunk_crc import ChunkCheck, checked_records, chunk_records
from vib_twin.bag.errors import BagError
from vib_twin.bag.mcap_format import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_SCHEMA,
    RECORD_HEAD,
    Record,
    chunk,
    records,
)
from vib_twin.bag.writer import BagWriter, Storage, typestore
from vib_twin.stopping import STOP

# a message record's content before its data: channel id, sequence, log time, publish time
_MESSAGE = struct.Struct("<HIQQ")
SQLITE_HEADER = b"SQLite format 3\x00"
# what a record is, by its opcode (https://mcap.dev/spec), to say where a file ends
_RECORD_NAMES = {
    0x01: "its header record",
    0x02: "its footer",
    0x03: "a schema record",
    0x04: "a channel record",
    0x05: "a message record",
    0x06: "a chunk",
    0x07: "a message index",
    0x08: "a chunk index",
    0x09: "an attachment",
    0x0A: "an attachment index",
    0x0B: "its statistics",
    0x0C: "a metadata record",
    0x0D: "a metadata index",
    0x0E: "a summary offset",
    0x0F: "its data end",
}


class ReindexError(BagError):
    """A bag cannot be reindexed; the message names the bag, file and what is wrong."""


@dataclass(frozen=True)
class MessageRecord:
    channel_id: int
    log_time: int
    data: bytes


@dataclass
class ScanResult:
    """What a sequential scan of one MCAP file found."""

    ended: bool = False  # reached the data's end (DataEnd or the footer)
    end_reason: str = ""  # why the scan stopped before a footer
    left_out: list[ChunkCheck] = field(default_factory=list)  # whole chunks that fail checks

    def reason(self) -> str:
        """Why the file was rewritten: the chunks left out, how the scan ended."""
        parts = [f"chunk at offset {c.offset} {c.problem}, left out" for c in self.left_out]
        return "; ".join([*parts, self.end_reason] if self.end_reason else parts)


class UnreadableError(Exception):
    """A storage file holds no complete message; the text says why ("it is empty ...")."""


@dataclass
class FileReport:
    path: Path
    recovered: bool  # rewritten from a damaged file
    messages: int
    damaged_copy: Path | None = None  # the original, renamed (it exists)
    end_reason: str = ""  # why it was rewritten, or why nothing in it is recoverable
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def set_aside(self) -> bool:
        """Nothing in it was recoverable: renamed ``*.damaged``, not listed."""
        return self.messages == 0 and self.damaged_copy is not None and not self.path.exists()


@dataclass
class ReindexReport:
    bag: Path
    files: list[FileReport]
    metadata_path: Path | None  # None: one file given alone (no metadata.yaml written)
    backup: Path | None


def _parse(record: Record) -> Schema | Channel | MessageRecord | None:
    """A schema, channel or message record (whole); None for the others, and for one whose
    fields do not parse (damaged bytes that still frame as a record)."""
    parsed: Schema | Channel | MessageRecord | None = None
    try:
        if record.opcode == OP_MESSAGE:
            channel_id, _, log_time, _ = _MESSAGE.unpack_from(record.body)
            parsed = MessageRecord(channel_id, log_time, record.body[_MESSAGE.size :])
        elif record.opcode in (OP_SCHEMA, OP_CHANNEL):
            stream = ReadDataStream(io.BytesIO(record.body))
            parsed = (Schema if record.opcode == OP_SCHEMA else Channel).read(stream)
    except Exception:  # mcap's and struct's errors alike: the record is not kept
        return None
    return parsed


def _record_name(opcode: int) -> str:
    return _RECORD_NAMES.get(opcode, f"a record of unknown opcode 0x{opcode:02x}")


def _chunk_records(record: Record, result: ScanResult) -> Iterator[Record]:
    """The whole records of a chunk record; one cut short (the file ends inside it) gives
    those its stored part holds. A whole chunk that fails its CRC or does not decompress
    gives none (it is noted in ``result``)."""
    try:
        found = chunk(record)
    except ValueError:
        return
    if record.whole:
        data, check = checked_records(found)
        if data is None:
            result.left_out.append(check)
            return
    else:
        try:
            data = chunk_records(found, whole=False)
        except ValueError:
            return
    yield from (r for r in records(io.BytesIO(data)) if r.whole)


def scan(path: Path, result: ScanResult) -> Iterator[Schema | Channel | MessageRecord]:
    """Every complete schema, channel and message record of an MCAP file, in file order;
    none from a file that does not start with the MCAP magic (``result`` says so)."""
    size = path.stat().st_size
    with path.open("rb") as file:
        if file.read(len(MAGIC)) != MAGIC:
            result.end_reason = (
                "it is empty: 0 bytes"
                if size == 0
                else f"it is not an MCAP file: its {size} bytes do not start with the MCAP magic"
            )
            return
        end = len(MAGIC)
        for record in records(file):
            end = record.offset + RECORD_HEAD.size + record.length
            if record.opcode in (OP_FOOTER, OP_DATA_END):
                result.ended = True
                return
            if not record.whole:
                result.end_reason = (
                    f"it ends inside {_record_name(record.opcode)} at offset {record.offset}: "
                    f"{len(record.body)} of the {record.length} bytes its head gives"
                )
            inner = _chunk_records(record, result) if record.opcode == OP_CHUNK else [record]
            for r in inner:
                parsed = _parse(r) if r.whole else None
                if parsed is not None:
                    yield parsed
        if not result.end_reason:
            where = (
                "inside a record's head"
                if end < size
                else "right after its MCAP magic"
                if end == len(MAGIC)
                else "after a whole record"
            )
            result.end_reason = (
                f"it ends {where} ({size} bytes), without the data end and footer of a "
                "closed file (its writer killed?)"
            )


def _describe(path: Path, result: ScanResult) -> tuple[metadata.FileMeta, bool]:
    """The file as one scan of it finds it (its channels in id order, their counts and
    times), and whether it is intact: its summary there, every chunk whole and sound."""
    store = typestore()
    summary = _summary(path)
    schemas: dict[int, str] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = {}
    start, end = 2**63 - 1, 0
    for record in chain(_summary_records(summary), scan(path, result)):
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = record
        else:
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
            start, end = min(start, record.log_time), max(end, record.log_time)
    topics = []
    for cid, channel in sorted(channels.items()):
        msgtype = schemas.get(channel.schema_id, "")
        qos = _qos(channel.metadata.get("offered_qos_profiles", ""))
        digest = store.hash_rihs01(msgtype) if msgtype in store.fielddefs else ""
        count = counts.get(cid, 0)
        topics.append(
            metadata.TopicMeta(channel.topic, msgtype, count, channel.message_encoding, qos, digest)
        )
    kept = {cid: n for cid, n in counts.items() if cid in channels}  # typed messages only
    meta = metadata.FileMeta(path, start if kept else 0, end if kept else 0, topics)
    whole = summary is not None and summary.statistics is not None
    if result.ended and not whole and not result.end_reason:
        result.end_reason = "its summary after the data is missing or cut short"
    return meta, whole and result.ended and not result.left_out


def _qos(text: str) -> list[metadata.QosProfile]:
    """A channel's ``offered_qos_profiles`` (the YAML of a list; '' for none, and for text
    that is not YAML: a damaged channel record keeps its topic, without profiles)."""
    try:
        loaded = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return list(loaded) if isinstance(loaded, list) else []


def _sqlite_meta(path: Path, roll_back: bool = False) -> metadata.FileMeta:
    """An sqlite3 storage file as its tables describe it (topics in id order); UnreadableError
    where its database is not whole (SQLite's quick check) or holds no rosbag2 tables. With
    ``roll_back`` it is opened for writing, so that SQLite rolls back a transaction its
    writer left unfinished (else it is only read)."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(len(SQLITE_HEADER))
    if head != SQLITE_HEADER:
        raise UnreadableError(
            "it is empty: 0 bytes"
            if size == 0
            else f"it is not an SQLite database: its {size} bytes do not start with the "
            "SQLite header"
        )
    try:
        conn = sqlite3.connect(f"file:{path}?mode={'rw' if roll_back else 'ro'}", uri=True)
        try:
            (check,) = conn.execute("PRAGMA quick_check").fetchone()
            if check != "ok":
                raise UnreadableError(f"its SQLite database ({size} bytes) is damaged: {check}")
            cursor = conn.execute("SELECT * FROM topics ORDER BY id")
            columns = [d[0] for d in cursor.description]
            rows = [dict(zip(columns, row, strict=True)) for row in cursor.fetchall()]
            stats = conn.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages "
                "GROUP BY topic_id"
            ).fetchall()
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise UnreadableError(
            f"its SQLite database ({size} bytes) cannot be read as a rosbag2 one: {exc}"
        ) from None
    counts = {int(tid): int(n) for tid, n, _, _ in stats}
    topics = [
        metadata.TopicMeta(
            str(row["name"]),
            str(row["type"]),
            counts.get(int(row["id"]), 0),
            str(row.get("serialization_format") or "cdr"),
            _qos(str(row.get("offered_qos_profiles") or "")),
            str(row.get("type_description_hash") or ""),
        )
        for row in rows
    ]
    ids = {int(row["id"]) for row in rows}  # (messages of no topic are not listed)
    timed = [(int(lo), int(hi)) for tid, _, lo, hi in stats if int(tid) in ids]
    start = min((lo for lo, _ in timed), default=0)
    end = max((hi for _, hi in timed), default=0)
    return metadata.FileMeta(path, start, end, topics)


def survey(path: Path) -> tuple[int, str]:
    """What ``reindex`` would keep of one storage file: (its complete messages, why it is
    not whole; '' if it is), found by the scan reindex makes, without writing anything."""
    if path.suffix == ".db3":
        try:
            return _sqlite_meta(path).message_count, ""
        except UnreadableError as exc:
            return 0, str(exc)
    result = ScanResult()
    meta, intact = _describe(path, result)
    return meta.message_count, "" if intact else result.reason()


def _rewrite(damaged: Path, target: Path, bag: Path) -> tuple[metadata.FileMeta, dict[str, int]]:
    """Write the complete messages of ``damaged`` into a new valid MCAP file ``target``."""
    store = typestore()
    result = ScanResult()
    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}  # channel id -> topic
    tmp_bag = bag / f".reindex_{target.stem}"
    try:
        with BagWriter(tmp_bag, Storage.MCAP) as writer:
            for record in chain(_summary_records(_summary(damaged)), scan(damaged, result)):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    schema = schemas.get(record.schema_id)
                    msgtype = schema.name if schema is not None else "?"
                    if msgtype not in store.fielddefs:
                        raise ReindexError(
                            f"bag {bag}: file {damaged.name}: topic {record.topic} has message "
                            f"type {msgtype!r}, unknown to the ROS 2 Jazzy typestore; cannot "
                            "rewrite it"
                        )
                    topics[record.id] = record.topic
                    qos = _qos(record.metadata.get("offered_qos_profiles", ""))
                    writer.add_topic(record.topic, msgtype, qos)
                elif record.channel_id in topics:  # (a message whose channel was lost: untyped)
                    writer.write(topics[record.channel_id], record.log_time, record.data)
        (written,) = writer.closed_files
        written.path.rename(target)
    finally:
        shutil.rmtree(tmp_bag, ignore_errors=True)  # ours
    return replace(written, path=target), dict(writer.counts)


def _summary(path: Path) -> Summary | None:
    """The file's summary section, if it has one that reads."""
    try:
        with path.open("rb") as f:
            return make_reader(f).get_summary()
    except Exception:  # no footer or summary: the scan finds what there is
        return None


def _summary_records(summary: Summary | None) -> list[Schema | Channel]:
    """The schemas and channels of a file's summary: a chunk left out may have held the
    records of channels whose messages are in other chunks."""
    return [] if summary is None else [*summary.schemas.values(), *summary.channels.values()]


def _split_index(path: Path) -> tuple[int, str]:
    stem = path.stem
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail), stem) if tail.isdigit() else (-1, stem)


def storage_files(path: Path) -> tuple[Path, list[Path], bool]:
    """(the bag directory, its storage files in split order, whether one file was given
    alone). A file beside a ``metadata.yaml`` belongs to that bag: the bag is reindexed."""
    path = Path(path)
    if not path.exists():
        raise ReindexError(f"bag {path} does not exist")
    if path.is_file():
        if path.suffix not in metadata.STORAGE_SUFFIXES:
            raise ReindexError(
                f"bag {path} is a file, not a bag: give the bag directory or one .mcap or .db3 file"
            )
        if metadata.reindex_target(path) != path:
            raise ReindexError(
                f"bag {path}: {path.name} is a file of the bag {path.parent} (beside its "
                f"{metadata.METADATA_FILE}); reindex the bag: {metadata.reindex_hint(path)}"
            )
        return path.parent, [path], True
    files = sorted(
        (p for p in path.iterdir() if p.suffix in metadata.STORAGE_SUFFIXES and p.is_file()),
        key=_split_index,
    )
    if not files:
        others = sorted(p.name for p in path.iterdir())
        raise ReindexError(f"bag {path} has no .mcap or .db3 file to reindex (it has {others})")
    if len({p.suffix for p in files}) > 1:
        raise ReindexError(
            f"bag {path} holds both .mcap and .db3 files ({', '.join(p.name for p in files)}); "
            "a bag has one storage: move the files of the other out"
        )
    return path, files, False


@dataclass
class _Found:
    """One storage file as the first pass found it: listed as it is (``meta``), to be
    rewritten (``recoverable``), or holding nothing to keep (neither)."""

    path: Path
    meta: metadata.FileMeta | None = None
    recoverable: bool = False
    reason: str = ""

    @property
    def damaged(self) -> Path:
        return self.path.with_name(self.path.name + ".damaged")


def _find(path: Path) -> _Found:
    if path.suffix == ".db3":
        journal = metadata.unfinished_journal(path)
        try:
            meta = _sqlite_meta(path, roll_back=journal is not None)
        except UnreadableError as exc:
            return _Found(path, reason=str(exc))
        if journal is None:
            return _Found(path, meta)
        return _Found(path, meta, reason=f"its unfinished transaction ({journal.name}) rolled back")
    result = ScanResult()
    meta, intact = _describe(path, result)
    if intact:
        return _Found(path, meta)
    return _Found(path, recoverable=meta.message_count > 0, reason=result.reason())


def reindex(bag: Path) -> ReindexReport:
    """Recover the damaged MCAP files of ``bag`` and write its ``metadata.yaml`` (none for
    one file given alone). Nothing is changed before every file has been read (but for
    SQLite's rollback of a transaction a writer left unfinished, as any opening for writing
    does)."""
    given = Path(bag)
    bag, files, alone = storage_files(given)
    try:
        found = [_find(path) for path in files]  # reads only
    except BaseException as exc:
        if isinstance(exc, KeyboardInterrupt) or STOP.requested:  # a signal: say so
            exc.add_note(f"bag {given}: reindex stopped while reading; nothing was changed")
        raise
    if not any(f.recoverable or (f.meta and f.meta.message_count) for f in found):
        reasons = "; ".join(
            f"{f.path.name} holds no complete message ({f.reason})" if f.reason
            else f"{f.path.name} holds no message"
            for f in found
        )  # fmt: skip
        raise ReindexError(f"bag {given}: nothing to recover: {reasons}; nothing was changed")
    taken = [f.damaged.name for f in found if f.meta is None and f.damaged.exists()]
    if taken:
        raise ReindexError(
            f"bag {given}: {', '.join(taken)} exists already; move it away before reindexing "
            "again (nothing was changed)"
        )
    done = _Progress()
    try:
        return _rebuild(given, bag, files, alone, found, done)
    except BaseException as exc:  # a signal, a failure: the bag as it was, never half-rebuilt
        if done.finished:  # a signal as it ended: it is rebuilt
            exc.add_note(f"bag {given}: reindexed in full before it stopped")
            raise
        with STOP.held(raise_after=False):
            for f in reversed(done.set_aside):
                f.path.unlink(missing_ok=True)  # our output; the user's file back
                f.damaged.rename(f.path)
        if isinstance(exc, KeyboardInterrupt) or STOP.requested:  # not the temporary bag's note
            exc.__notes__ = [
                f"bag {given}: reindex stopped before it finished; the bag is as it was"
            ]
        raise


@dataclass
class _Progress:
    """How far :func:`_rebuild` got: the files renamed ``*.damaged`` so far (put back if it
    does not finish), and whether it finished."""

    set_aside: list[_Found] = field(default_factory=list)
    finished: bool = False


def _rebuild(
    given: Path,
    bag: Path,
    files: list[Path],
    alone: bool,
    found: list[_Found],
    done: _Progress,
) -> ReindexReport:
    """:func:`reindex`'s changes: each damaged file set aside (noted in ``done``) and
    rewritten, then ``metadata.yaml``."""
    reports: list[FileReport] = []
    metas: list[metadata.FileMeta] = []
    for f in found:
        if f.meta is not None:  # intact (an sqlite3 file: rolled back to its last commit)
            counts = {t.name: t.count for t in f.meta.topics}
            recovered = bool(f.reason)
            reports.append(
                FileReport(f.path, recovered, f.meta.message_count, None, f.reason, counts)
            )
            metas.append(f.meta)
            continue
        with STOP.held():  # renamed and noted together
            f.path.rename(f.damaged)
            done.set_aside.append(f)
        report = FileReport(f.path, False, 0, f.damaged, f.reason)
        if f.recoverable:
            meta, counts = _rewrite(f.damaged, f.path, bag)
            # the first pass's reason: it also read the summary (the second one does not)
            report = FileReport(f.path, True, sum(counts.values()), f.damaged, f.reason, counts)
            if report.messages:
                metas.append(meta)
            else:  # its messages' channels were lost: nothing kept after all
                f.path.unlink()
        reports.append(report)
    if alone:
        done.finished = True
        return ReindexReport(given, reports, None, None)
    # a bag rebuilt from damaged files does not hold its whole run: it is marked cut short
    marks = [_cut_short_mark(bag)]
    for r in reports:
        if r.recovered:
            marks.append(f"{r.path.name} recovered by `vib-twin bag reindex` ({r.end_reason})")
        elif r.set_aside and r.damaged_copy is not None:
            marks.append(
                f"{r.path.name} set aside as {r.damaged_copy.name} by `vib-twin bag reindex`: "
                f"it holds no complete message ({r.end_reason})"
            )
    mark = "; ".join(m for m in marks if m)
    target = bag / metadata.METADATA_FILE
    backup = None
    storage = Storage.SQLITE3 if files[0].suffix == ".db3" else Storage.MCAP
    with STOP.held():  # the old metadata.yaml kept and the new one written, or neither
        if target.exists():
            backup = _free_name(target.with_name(target.name + ".bak"))
            target.replace(backup)
        metadata.write(bag, metas, storage.value, {metadata.CUT_SHORT: mark} if mark else None)
        done.finished = True
    return ReindexReport(given, reports, target, backup)


def _cut_short_mark(bag: Path) -> str:
    """The cut-short mark of the bag's metadata.yaml, if it has one that can be read."""
    try:
        return metadata.cut_short(metadata.read(bag))
    except BagError:
        return ""


def _free_name(path: Path) -> Path:
    """``path``, or ``path.1``, ``path.2`` ... whichever does not exist yet."""
    n, candidate = 0, path
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}.{n}")
    return candidate
