"""MCAP chunk CRCs: written with every chunk, checked wherever a chunk's records are read.

A chunk record stores ``uncompressed_crc``, the CRC-32 (zlib's) of its uncompressed
records; 0 means "not computed" (https://mcap.dev/spec#chunk-op0x06), so chunks written
before vib_twin computed CRCs read unchecked. :func:`check_files` reads every chunk of a
bag once, when the bag is opened (:class:`vib_twin.bag.reader.Bag`), and names a damaged
one by its file and offset; ``reindex`` leaves such chunks out.
"""

from __future__ import annotations

import sys
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from vib_twin.bag.errors import BagError
from vib_twin.bag.mcap_format import MAGIC, OP_CHUNK, OP_DATA_END, OP_FOOTER, Chunk, chunk, records
from vib_twin.bag.metadata import reindex_hint

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd


def records_crc(pieces: Iterable[bytes | memoryview]) -> int:
    """The CRC-32 of a chunk's uncompressed records, given in pieces (in order)."""
    crc = 0
    for piece in pieces:
        crc = zlib.crc32(piece, crc)
    return crc


@dataclass(frozen=True)
class ChunkCheck:
    """One chunk of an MCAP file, as it was checked."""

    offset: int  # of the chunk record in its file
    stored_crc: int  # 0: not computed by its writer
    computed_crc: int | None  # None where the stored one is 0 or the records were not had
    error: str = ""  # why its records could not be had (a compression that fails)
    compression: str = ""

    @property
    def problem(self) -> str:
        """What is wrong with the chunk ('' if nothing)."""
        if self.error:
            return f"does not decompress ({self.error})"
        if self.stored_crc and self.computed_crc != self.stored_crc:
            return (
                f"fails its CRC (stored 0x{self.stored_crc:08x}, "
                f"computed 0x{self.computed_crc or 0:08x})"
            )
        return ""


def chunk_records(c: Chunk, whole: bool = True) -> bytes:
    """The chunk's uncompressed records; ValueError where they do not decompress to the
    size the chunk says. Not ``whole`` (the record cut short): what its stored part gives."""
    if c.compression == "":
        return c.stored
    if c.compression != "zstd":
        raise ValueError(f"compression {c.compression!r} is not supported (zstd or none)")
    try:
        if not whole:
            return zstd.ZstdDecompressor().decompress(c.stored)[: c.records_size]
        data = zstd.decompress(c.stored)
    except zstd.ZstdError as exc:
        raise ValueError(str(exc)) from None
    if len(data) != c.records_size:
        raise ValueError(f"{len(data)} bytes, the chunk says {c.records_size}")
    return data


def checked_records(c: Chunk) -> tuple[bytes | None, ChunkCheck]:
    """A whole chunk's records (None where they fail) and its check."""
    try:
        data = chunk_records(c)
    except ValueError as exc:
        return None, ChunkCheck(c.offset, c.crc, None, str(exc), c.compression)
    check = ChunkCheck(c.offset, c.crc, zlib.crc32(data) if c.crc else None, "", c.compression)
    return (None if check.problem else data), check


def scan_chunks(path: Path) -> Iterator[ChunkCheck]:
    """Every chunk of an MCAP file in file order, its CRC checked where it has one. The scan
    ends at DataEnd or the footer, or at a record cut short (a writer killed: the file's
    check when it is opened names that)."""
    with path.open("rb") as file:
        file.seek(len(MAGIC))
        for record in records(file):
            if record.opcode in (OP_DATA_END, OP_FOOTER) or not record.whole:
                return
            if record.opcode != OP_CHUNK:
                continue
            try:
                found = chunk(record)
            except ValueError as exc:
                yield ChunkCheck(record.offset, 0, None, str(exc))
                continue
            yield checked_records(found)[1]


@dataclass(frozen=True)
class ChunkTally:
    """What :func:`check_files` read: the MCAP chunks, how many have a CRC, compressions."""

    chunks: int = 0
    with_crc: int = 0
    compressions: frozenset[str] = frozenset()


def check_files(bag: Path, files: Sequence[Path]) -> ChunkTally:
    """Check every chunk of the bag's MCAP files; BagError naming the first damaged one."""
    chunks = with_crc = 0
    compressions: set[str] = set()
    for path in files:
        if path.suffix != ".mcap":
            continue
        for check in scan_chunks(path):
            if check.problem:
                raise BagError(
                    f"bag {bag}: {path.name}: chunk at offset {check.offset} {check.problem}: "
                    f"the file is damaged; {reindex_hint(bag)} keeps every other chunk"
                )
            chunks += 1
            with_crc += check.stored_crc != 0
            compressions.add(check.compression)
    return ChunkTally(chunks, with_crc, frozenset(compressions))
