"""``vib-twin bag info``: what ``ros2 bag info`` shows, from the bag's files and messages."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from vib_twin.bag.reader import Bag

STORAGES = {".mcap": "mcap", ".db3": "sqlite3"}  # a file alone: its storage by its suffix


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
    cut_short: str = ""  # why its writing stopped before the run ended ('' if it did not)


def bag_info(path: Path, check: bool = False) -> BagInfo:
    """The bag's description, from its files and messages; with ``check``, the tally of its
    MCAP chunks and their CRCs (every chunk is checked when a bag is opened)."""
    path = Path(path)
    with Bag(path) as bag:
        first: dict[int, int] = {}
        last: dict[int, int] = {}
        seen: dict[int, int] = {}
        for conn, t, _raw in bag.raw():
            key = conn.id
            first.setdefault(key, t)
            last[key] = t
            seen[key] = seen.get(key, 0) + 1
        topics = []
        for c in bag.connections:
            n = seen.get(c.id, 0)
            span = last.get(c.id, 0) - first.get(c.id, 0)
            rate = (n - 1) / (span * 1e-9) if n >= 2 and span > 0 else None
            fmt = getattr(c.ext, "serialization_format", "cdr")
            topics.append(TopicInfo(c.topic, c.msgtype, n, rate, fmt))
    info = bag.metadata
    if info.get("compression_format"):
        compression = f"{info['compression_format']} ({info.get('compression_mode', '')})"
    else:
        compression = ", ".join(f"{k} (chunks)" for k in sorted(bag.chunks.compressions - {""}))
    start = min(first.values(), default=0)
    end = max(last.values(), default=0)
    return BagInfo(
        bag=str(path),
        files=[p.name for p in bag.paths],
        storage=str(info.get("storage_identifier", "")) or STORAGES[path.suffix],
        compression=compression,
        size_bytes=sum(
            p.stat().st_size for p in (path.iterdir() if path.is_dir() else [path]) if p.is_file()
        ),
        start_ns=start,
        end_ns=end,
        duration_s=(end - start) * 1e-9,
        message_count=sum(t.count for t in topics),
        topics=topics,
        chunks=(bag.chunks.chunks, bag.chunks.with_crc) if check else None,
        cut_short=bag.cut_short,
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
    if i.cut_short:
        lines.insert(-1, f"Cut short:         {i.cut_short}")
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
