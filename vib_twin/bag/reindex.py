"""``vib-twin bag reindex``: rebuild ``metadata.yaml`` and recover MCAP files cut short.

A writer killed with SIGKILL leaves an MCAP file without summary section and footer, maybe
with a truncated last chunk or record, and no (or a stale) ``metadata.yaml``. Each ``.mcap``
file of the bag is read record by record from the start (our own parser of the MCAP record
framing, so a truncated end only ends the scan): every complete message is kept, with its
channel, schema, log time and serialized bytes; an uncompressed chunk cut short still gives
the complete messages in it, a zstd chunk cut short what the decompressor can decode. A
whole chunk that fails its CRC or does not decompress is left out and named (the file's
summary, if it has one, still gives the channels it may have held). A
damaged file is renamed ``*.mcap.damaged`` (never deleted) and written again, valid and
indexed, with rosbags' Writer; intact files are kept as they are. ``metadata.yaml`` is then
written from the files' contents (an old one is kept as ``metadata.yaml.bak``).
"""

from __future__ import annotations

import struct
import sys
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path

from mcap.reader import make_reader

from vib_twin.bag import metadata
from vib_twin.bag.chunk_crc import ChunkCheck, first_fault
from vib_twin.bag.errors import BagError
from vib_twin.bag.writer import BagWriter, Storage, typestore

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

MAGIC = b"\x89MCAP\x30\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x02, 3, 4, 5, 6, 0x0F


class ReindexError(BagError):
    """A bag cannot be reindexed; the message names the bag, file and what is wrong."""


@dataclass(frozen=True)
class SchemaRecord:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRecord:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class MessageRecord:
    channel_id: int
    log_time: int
    data: bytes


Record = SchemaRecord | ChannelRecord | MessageRecord


@dataclass
class ScanResult:
    """What a sequential scan of one MCAP file found."""

    complete: bool = False  # reached the footer: the file is intact
    end_reason: str = ""  # why the scan stopped before a footer
    truncated_bytes: int = 0  # bytes of the last, incomplete record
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


class _Buf:
    """Little-endian reads from a bytes object; raises EOFError past the end."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, n: int) -> memoryview:
        if self.pos + n > len(self.data):
            raise EOFError
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return int(struct.unpack("<H", self.take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack("<I", self.take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack("<Q", self.take(8))[0])

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode("utf8")

    def left(self) -> int:
        return len(self.data) - self.pos


def _parse(opcode: int, body: memoryview) -> Record | None:
    b = _Buf(body)
    if opcode == OP_SCHEMA:
        sid, name, enc = b.u16(), b.string(), b.string()
        return SchemaRecord(sid, name, enc, bytes(b.take(b.u32())))
    if opcode == OP_CHANNEL:
        cid, sid, topic, enc = b.u16(), b.u16(), b.string(), b.string()
        meta_b = _Buf(b.take(b.u32()))
        meta: dict[str, str] = {}
        while meta_b.left():
            key = meta_b.string()
            meta[key] = meta_b.string()
        return ChannelRecord(cid, sid, topic, enc, meta)
    if opcode == OP_MESSAGE:
        cid, _seq, log_time, _pub = b.u16(), b.u32(), b.u64(), b.u64()
        return MessageRecord(cid, log_time, bytes(b.take(b.left())))
    return None


def _records_in(data: memoryview) -> Iterator[Record]:
    """Records inside a chunk's (possibly truncated) records area: the complete ones."""
    b = _Buf(data)
    while b.left() >= 9:
        opcode = b.data[b.pos]
        b.pos += 1
        length = b.u64()
        if length > b.left():
            return
        record = _parse(opcode, b.take(length))
        if record is not None:
            yield record


def _chunk_records(
    body: memoryview, whole: bool, offset: int, result: ScanResult
) -> Iterator[Record]:
    """Records of the chunk record at ``offset``; ``whole`` False: the chunk was cut short.
    A whole chunk that fails its CRC or does not decompress gives none (it is noted in
    ``result``); a cut one cannot be checked and gives what it holds whole."""
    b = _Buf(body)
    try:
        b.u64(), b.u64()
        uncompressed_size = b.u64()
        crc = b.u32()
        compression = b.string()
        size = b.u64()
    except EOFError:
        return
    stored = b.data[b.pos : b.pos + size]
    if compression == "":
        data = stored
    elif compression == "zstd":
        try:
            raw = (
                zstd.decompress(bytes(stored))
                if whole
                else zstd.ZstdDecompressor().decompress(bytes(stored))
            )
        except zstd.ZstdError as exc:
            if whole:
                result.left_out.append(ChunkCheck(offset, crc, None, str(exc)))
            return
        data = memoryview(raw[:uncompressed_size])
    else:
        raise ReindexError(f"chunk compression {compression!r} is not supported (zstd or none)")
    if whole and crc:
        computed = zlib.crc32(data)
        if computed != crc:
            result.left_out.append(ChunkCheck(offset, crc, computed))
            return
    yield from _records_in(data)


def scan(path: Path, result: ScanResult) -> Iterator[Record]:
    """Every complete schema, channel and message record of an MCAP file, in file order."""
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise ReindexError(f"{path} is not an MCAP file (no MCAP magic at the start)")
    b = _Buf(data)
    b.pos = len(MAGIC)
    while True:
        if b.left() == 0:
            result.end_reason = "file ends without footer (writer killed?)"
            return
        if b.left() < 9:
            result.end_reason = "file ends inside a record header"
            result.truncated_bytes = b.left()
            return
        opcode = b.data[b.pos]
        b.pos += 1
        length = b.u64()
        if length > b.left():
            result.end_reason = (
                f"last record (opcode 0x{opcode:02x}) truncated: {b.left()} of {length} bytes"
            )
            result.truncated_bytes = b.left() + 9
            if opcode == OP_CHUNK:
                yield from _chunk_records(b.take(b.left()), False, b.pos - 9, result)
            return
        body = b.take(length)
        if opcode == OP_CHUNK:
            yield from _chunk_records(body, True, b.pos - 9 - length, result)
        elif opcode in (OP_FOOTER, OP_DATA_END):
            result.complete = opcode == OP_FOOTER or _has_footer(data)
            return
        else:
            record = _parse(opcode, body)
            if record is not None:
                yield record


def _has_footer(data: bytes) -> bool:
    return len(data) >= 2 * len(MAGIC) + 9 and data.endswith(MAGIC)


def is_intact(path: Path) -> bool:
    """True if the MCAP file has its summary and footer (readable by index)."""
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:
        return False
    return summary is not None and summary.statistics is not None


def mcap_file_meta(path: Path) -> metadata.FileMeta:
    """Per-file description of an intact MCAP file, counted from its messages."""
    store = typestore()
    counts: dict[int, int] = {}
    start, end = 2**63 - 1, 0
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.id] = counts.get(channel.id, 0) + 1
            start = min(start, message.log_time)
            end = max(end, message.log_time)
        topics = []
        for cid, channel in sorted(summary.channels.items()):
            schema = summary.schemas.get(channel.schema_id)
            msgtype = schema.name if schema is not None else ""
            qos = channel.metadata.get("offered_qos_profiles", "")
            topics.append(
                metadata.TopicMeta(
                    name=channel.topic,
                    msgtype=msgtype,
                    count=counts.get(cid, 0),
                    serialization_format=channel.message_encoding,
                    offered_qos_profiles=_qos(qos),
                    type_description_hash=(
                        store.hash_rihs01(msgtype) if msgtype in store.fielddefs else ""
                    ),
                )
            )
    if not counts:
        start = end = 0
    return metadata.FileMeta(path, start, end, topics)


def _qos(text: str) -> object:
    import yaml

    loaded = yaml.safe_load(text) if text else []
    return loaded if loaded is not None else []


def _rewrite(damaged: Path, target: Path, bag: Path) -> tuple[ScanResult, dict[str, int]]:
    """Write the complete messages of ``damaged`` into a new valid MCAP file ``target``."""
    store = typestore()
    result = ScanResult()
    schemas: dict[int, SchemaRecord] = {}
    channels: dict[int, ChannelRecord] = {}
    tmp_bag = bag / f".reindex_{target.stem}"
    writer = BagWriter(tmp_bag, Storage.MCAP)
    writer.open()
    try:
        for record in chain(_summary_records(damaged), scan(damaged, result)):
            if isinstance(record, SchemaRecord):
                schemas[record.id] = record
            elif isinstance(record, ChannelRecord):
                channels[record.id] = record
                schema = schemas.get(record.schema_id)
                msgtype = schema.name if schema is not None else "?"
                if msgtype not in store.fielddefs:
                    raise ReindexError(
                        f"bag {bag}: file {damaged.name}: topic {record.topic} has message type "
                        f"{msgtype!r}, unknown to the ROS 2 Jazzy typestore; cannot rewrite it"
                    )
                writer.add_topic(record.topic, msgtype)
            else:
                channel = channels.get(record.channel_id)
                if channel is None:
                    continue  # a message whose channel record was lost: cannot be typed
                writer.write(channel.topic, record.log_time, record.data)
    except BaseException:
        writer.close()
        _remove_tree(tmp_bag)
        raise
    writer.close()
    (written,) = writer.files
    written.rename(target)
    _remove_tree(tmp_bag)
    return result, dict(writer.counts)


def _summary_records(path: Path) -> list[SchemaRecord | ChannelRecord]:
    """The schemas and channels of a file's summary, if it has one: a chunk left out may
    have held the records of channels whose messages are in other chunks."""
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # no footer or summary: the scan finds what there is
        return []
    if summary is None:
        return []
    records: list[SchemaRecord | ChannelRecord] = [
        SchemaRecord(s.id, s.name, s.encoding, bytes(s.data)) for s in summary.schemas.values()
    ]
    for c in summary.channels.values():
        records.append(
            ChannelRecord(c.id, c.schema_id, c.topic, c.message_encoding, dict(c.metadata))
        )
    return records


def _remove_tree(path: Path) -> None:
    """Remove our own temporary bag directory (its files were written by us)."""
    if not path.exists():
        return
    for child in path.iterdir():
        child.unlink()
    path.rmdir()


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
        if is_intact(path) and first_fault([path]) is None:
            meta = mcap_file_meta(path)
            reports.append(FileReport(path, False, meta.message_count, counts=_counts(meta)))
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
            result, counts = _rewrite(damaged, path, bag)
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
        meta = mcap_file_meta(path)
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
    target = bag / metadata.METADATA_FILE
    backup = None
    if target.exists():
        backup = _free_name(target.with_name(target.name + ".bak"))
        target.replace(backup)
    metadata.write(bag, metas, Storage.MCAP.value)
    return ReindexReport(bag, reports, target, backup)


def _free_name(path: Path) -> Path:
    """``path``, or ``path.1``, ``path.2`` ... whichever does not exist yet."""
    n, candidate = 0, path
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}.{n}")
    return candidate


def _counts(meta: metadata.FileMeta) -> dict[str, int]:
    return {t.name: t.count for t in meta.topics}
