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
``metadata.yaml`` is then written from the files' contents (an old one is kept as
``metadata.yaml.bak``), marked cut short where a file was recovered.
"""

from __future__ import annotations

import io
import shutil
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

# a message record's content before its data: channel id, sequence, log time, publish time
_MESSAGE = struct.Struct("<HIQQ")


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


@dataclass
class FileReport:
    path: Path
    recovered: bool  # rewritten from a damaged file
    messages: int
    damaged_copy: Path | None = None
    end_reason: str = ""
    counts: dict[str, int] = field(default_factory=dict)


@dataclass
class ReindexReport:
    bag: Path
    files: list[FileReport]
    metadata_path: Path
    backup: Path | None


def _parse(record: Record) -> Schema | Channel | MessageRecord | None:
    """A schema, channel or message record (whole); None for the others."""
    if record.opcode == OP_MESSAGE:
        channel_id, _, log_time, _ = _MESSAGE.unpack_from(record.body)
        return MessageRecord(channel_id, log_time, record.body[_MESSAGE.size :])
    stream = ReadDataStream(io.BytesIO(record.body))
    parsed: Schema | Channel | None = None
    if record.opcode == OP_SCHEMA:
        parsed = Schema.read(stream)
    elif record.opcode == OP_CHANNEL:
        parsed = Channel.read(stream)
    return parsed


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
    """Every complete schema, channel and message record of an MCAP file, in file order."""
    with path.open("rb") as file:
        if file.read(len(MAGIC)) != MAGIC:
            raise ReindexError(f"{path} is not an MCAP file (no MCAP magic at the start)")
        end = len(MAGIC)
        for record in records(file):
            end = record.offset + RECORD_HEAD.size + record.length
            if record.opcode in (OP_FOOTER, OP_DATA_END):
                result.ended = True
                return
            if not record.whole:
                result.end_reason = (
                    f"last record (opcode 0x{record.opcode:02x}) truncated: "
                    f"{len(record.body)} of {record.length} bytes"
                )
            inner = _chunk_records(record, result) if record.opcode == OP_CHUNK else [record]
            for r in inner:
                parsed = _parse(r) if r.whole else None
                if parsed is not None:
                    yield parsed
        if not result.end_reason:
            inside = end < path.stat().st_size
            result.end_reason = "file ends " + (
                "inside a record header" if inside else "without footer (writer killed?)"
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
    meta = metadata.FileMeta(path, start if counts else 0, end if counts else 0, topics)
    whole = summary is not None and summary.statistics is not None
    return meta, whole and result.ended and not result.left_out


def _qos(text: str) -> list[metadata.QosProfile]:
    """A channel's ``offered_qos_profiles`` (the YAML of a list; '' for none)."""
    loaded = yaml.safe_load(text) if text else []
    return list(loaded) if isinstance(loaded, list) else []


def _rewrite(
    damaged: Path, target: Path, bag: Path
) -> tuple[ScanResult, metadata.FileMeta, dict[str, int]]:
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
    return result, replace(written, path=target), dict(writer.counts)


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


def mcap_files(bag: Path) -> list[Path]:
    bag = Path(bag)
    if not bag.exists():
        raise ReindexError(f"bag {bag} does not exist")
    if not bag.is_dir():
        raise ReindexError(f"bag {bag} is not a directory (a rosbag2 bag is a directory)")
    files = sorted(bag.glob("*.mcap"), key=_split_index)
    if not files:
        others = sorted(p.name for p in bag.iterdir())
        raise ReindexError(
            f"bag {bag} has no .mcap file to reindex (it has {others}); reindex handles MCAP bags"
        )
    return files


def reindex(bag: Path) -> ReindexReport:
    """Recover the damaged MCAP files of ``bag`` and write its ``metadata.yaml``."""
    bag = Path(bag)
    files = mcap_files(bag)
    reports: list[FileReport] = []
    metas: list[metadata.FileMeta] = []
    for path in files:
        meta, intact = _describe(path, ScanResult())
        if intact:
            counts = {t.name: t.count for t in meta.topics}
            reports.append(FileReport(path, False, meta.message_count, counts=counts))
            metas.append(meta)
            continue
        damaged = path.with_name(path.name + ".damaged")
        if damaged.exists():
            raise ReindexError(
                f"bag {bag}: {damaged.name} exists already; move it away before reindexing "
                f"{path.name} again"
            )
        path.rename(damaged)
        try:
            result, meta, counts = _rewrite(damaged, path, bag)
        except BaseException:
            if path.exists():
                path.unlink()  # our partial output; the user's data is back in place below
            damaged.rename(path)
            raise
        total = sum(counts.values())
        if total == 0:
            path.unlink()  # an empty file we wrote; the damaged original stays aside
            reports.append(FileReport(path, True, 0, damaged, result.reason(), counts))
            continue
        reports.append(FileReport(path, True, total, damaged, result.reason(), counts))
        metas.append(meta)
    if not any(m.message_count for m in metas):
        for r in reports:
            if r.damaged_copy is not None and not r.path.exists():
                r.damaged_copy.rename(r.path)  # put the user's files back as they were
        reasons = "; ".join(f"{r.path.name}: {r.end_reason or 'no messages'}" for r in reports)
        raise ReindexError(
            f"bag {bag}: nothing recoverable, no complete message with its channel and "
            f"schema ({reasons})"
        )
    # a bag rebuilt from damaged files does not hold its whole run: it is marked cut short
    marks = [_cut_short_mark(bag)] + [
        f"{r.path.name} recovered by `vib-twin bag reindex` ({r.end_reason})"
        for r in reports
        if r.recovered
    ]
    mark = "; ".join(m for m in marks if m)
    target = bag / metadata.METADATA_FILE
    backup = None
    if target.exists():
        backup = _free_name(target.with_name(target.name + ".bak"))
        target.replace(backup)
    metadata.write(bag, metas, Storage.MCAP.value, {metadata.CUT_SHORT: mark} if mark else None)
    return ReindexReport(bag, reports, target, backup)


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
