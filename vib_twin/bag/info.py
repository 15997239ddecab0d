"""``vib-twin bag info``: what ``ros2 bag info`` shows, from the bag's files and messages."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from vib_twin.bag import chunk_crc, metadata
from vib_twin.bag.errors import BagError
from vib_twin.bag.reader import _open, check_bag


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    msgtype: str
    count: int
    rate_hz: float | None  # (count - 1) / (last - first bag time); None below 2 messages
    serialization_format: str


@dataclass(frozen=True)
class BagInfo:
    bag: str
    files: list[str]
    storage: str
    compression: str  # "zstd (chunks)", "" for none
    size_bytes: int
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: list[TopicInfo]
    chunks: tuple[int, int] | None = None  # checked: MCAP chunks, of them with a CRC

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _compression(bag: Path, files: list[Path], storage: str, info: dict[str, Any]) -> str:
    if info.get("compression_format"):
        return f"{info['compression_format']} ({info.get('compression_mode', '')})"
    if storage != "mcap":
        return ""
    kinds: set[str] = set()
    for f in files:
        if f.suffix != ".mcap":
            continue
        try:
            with f.open("rb") as fh:
                summary = make_reader(fh).get_summary()
        except Exception as exc:
            raise BagError(
                f"bag {bag}: {f.name} has no readable summary ({exc}); "
                "run `vib-twin bag reindex` on it"
            ) from None
        if summary is not None:
            kinds |= {c.compression for c in summary.chunk_indexes}
    kinds.discard("")
    return ", ".join(f"{k} (chunks)" for k in sorted(kinds))


def bag_info(bag: Path, check: bool = False) -> BagInfo:
    """The bag's description; with ``check``, every chunk of its MCAP files is read and its
    CRC checked first (BagError naming the first damaged one)."""
    bag = Path(bag)
    # the analysis's checks, with their one-line messages: a missing, stale or unreadable
    # metadata.yaml, a file cut short (each names the bag and file, and `bag reindex`)
    check_bag(bag)
    if bag.is_file():
        raise BagError(f"bag {bag}: give the bag directory (with {metadata.METADATA_FILE})")
    info = metadata.read(bag)
    storage = str(info.get("storage_identifier", ""))
    files = [bag / Path(p).name for p in info.get("relative_file_paths", [])]
    chunks = chunk_crc.check_files(bag, files) if check else None
    reader = _open(bag)
    try:
        first: dict[int, int] = {}
        last: dict[int, int] = {}
        seen: dict[int, int] = {}
        for conn, t, _raw in reader.messages():
            key = conn.id
            first.setdefault(key, t)
            last[key] = t
            seen[key] = seen.get(key, 0) + 1
        topics = []
        for c in reader.connections:
            n = seen.get(c.id, 0)
            span = last.get(c.id, 0) - first.get(c.id, 0)
            rate = (n - 1) / (span * 1e-9) if n >= 2 and span > 0 else None
            fmt = getattr(c.ext, "serialization_format", "cdr")
            topics.append(TopicInfo(c.topic, c.msgtype, n, rate, fmt))
    finally:
        reader.close()
    start = min(first.values(), default=0)
    end = max(last.values(), default=0)
    size = sum(p.stat().st_size for p in bag.iterdir() if p.is_file())
    return BagInfo(
        bag=str(bag),
        files=[f.name for f in files],
        storage=storage,
        compression=_compression(bag, files, storage, info),
        size_bytes=size,
        start_ns=start,
        end_ns=end,
        duration_s=(end - start) * 1e-9,
        message_count=sum(t.count for t in topics),
        topics=topics,
        chunks=chunks,
    )


def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{n} B"
        value /= 1024
    return f"{n} B"


def _time(ns: int) -> str:
    stamp = datetime.fromtimestamp(ns * 1e-9, tz=UTC).strftime("%b %d %Y %H:%M:%S.%f")
    return f"{stamp} UTC ({ns * 1e-9:.9f})"


def format_info(i: BagInfo) -> str:
    lines = [
        f"Files:             {', '.join(i.files)}",
        f"Bag size:          {_size(i.size_bytes)}",
        f"Storage id:        {i.storage}",
        f"Compression:       {i.compression or 'none'}",
        f"Duration:          {i.duration_s:.9f} s",
        f"Start:             {_time(i.start_ns)}",
        f"End:               {_time(i.end_ns)}",
        f"Messages:          {i.message_count}",
        "Topic information:",
    ]
    if i.chunks is not None:
        chunks, with_crc = i.chunks
        if not chunks:
            verdict = f"no MCAP chunk to check ({i.storage} storage)"
        elif not with_crc:
            verdict = f"{chunks} chunks read: none has a CRC (not computed)"
        elif with_crc < chunks:
            verdict = (
                f"{chunks} chunks read: every CRC matches "
                f"({chunks - with_crc} without CRC: not computed)"
            )
        else:
            verdict = f"{chunks} chunks read: every CRC matches"
        lines.insert(-1, f"Check:             {verdict}")
    width = max((len(t.topic) for t in i.topics), default=0)
    for t in i.topics:
        rate = f"{t.rate_hz:10.3f} Hz" if t.rate_hz is not None else f"{'-':>10s} Hz"
        lines.append(
            f"  {t.topic:<{width}s}  {t.msgtype:<28s} count {t.count:8d}  {rate}  "
            f"{t.serialization_format}"
        )
    return "\n".join(lines)
