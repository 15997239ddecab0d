"""MCAP chunk CRCs: written with every chunk, checked wherever a chunk's records are read.

A chunk record stores ``uncompressed_crc``, the CRC-32 (zlib's) of its uncompressed
records; 0 means "not computed" (https://mcap.dev/spec#chunk-op0x06), so chunks written
before vib_twin computed CRCs read unchecked. rosbags' reader checks the CRC of every chunk
it decompresses but says only "Chunk checksum mismatch."; :func:`scan_chunks` says which
chunk, by its offset in the file, for the one-line error of :func:`fault_message`.
"""

from __future__ import annotations

import struct
import sys
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from vib_twin.bag.errors import BagError

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

OP_CHUNK, OP_FOOTER, OP_DATA_END = 0x06, 0x02, 0x0F
MAGIC_SIZE = 8
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, content length
# a chunk's content: message start and end time, uncompressed size, uncompressed CRC, then
# the compression (a length-prefixed string) and the records' stored size
_CHUNK_HEAD = struct.Struct("<QQQI")


def records_crc(pieces: Iterable[bytes | memoryview]) -> int:
    """The CRC-32 of a chunk's uncompressed records, given in pieces (in order)."""
    crc = 0
    for piece in pieces:
        crc = zlib.crc32(piece, crc)
    return crc


@dataclass(frozen=True)
class ChunkCheck:
    """One chunk of an MCAP file, as :func:`scan_chunks` found it."""

    offset: int  # of the chunk record in its file
    stored_crc: int  # 0: not computed by its writer
    computed_crc: int | None  # None where the stored one is 0 or the records were not had
    error: str = ""  # why its records could not be had (a compression that fails)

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


def _records(stored: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return stored
    if compression != "zstd":
        raise ValueError(f"compression {compression!r} is not supported (zstd or none)")
    try:
        records = zstd.decompress(stored)
    except zstd.ZstdError as exc:
        raise ValueError(str(exc)) from None
    if len(records) != size:
        raise ValueError(f"{len(records)} bytes, the chunk says {size}")
    return records


def scan_chunks(path: Path) -> Iterator[ChunkCheck]:
    """Every chunk of an MCAP file in file order, its CRC checked where it has one.

    The scan follows the record framing from the header; it ends at DataEnd or the footer,
    or at a record cut short (a writer killed: the readers name that)."""
    with path.open("rb") as file:
        size = file.seek(0, 2)
        file.seek(MAGIC_SIZE)
        while True:
            head = file.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            offset = file.tell() - _RECORD_HEAD.size
            if opcode in (OP_DATA_END, OP_FOOTER) or file.tell() + length > size:
                return
            if opcode != OP_CHUNK:
                file.seek(length, 1)
                continue
            if length < _CHUNK_HEAD.size + 12:
                return
            body = file.read(length)
            _, _, records_size, crc = _CHUNK_HEAD.unpack_from(body)
            try:
                at = _CHUNK_HEAD.size
                (name_size,) = struct.unpack_from("<I", body, at)
                compression = body[at + 4 : at + 4 + name_size].decode("utf8", "replace")
                at += 4 + name_size
                (stored_size,) = struct.unpack_from("<Q", body, at)
                if at + 8 + stored_size > length:
                    raise ValueError("its records run past the chunk record")
                if not crc and not compression:
                    yield ChunkCheck(offset, 0, None)  # nothing to check
                    continue
                records = _records(body[at + 8 : at + 8 + stored_size], compression, records_size)
            except (ValueError, struct.error) as exc:
                yield ChunkCheck(offset, crc, None, str(exc))
                continue
            yield ChunkCheck(offset, crc, zlib.crc32(records) if crc else None)


def fault_message(bag: Path, file_name: str, chunk: ChunkCheck) -> str:
    """The one line that names a damaged chunk and what to do."""
    return (
        f"bag {bag}: {file_name}: chunk at offset {chunk.offset} {chunk.problem}: the file is "
        f"damaged; `vib-twin bag reindex {bag}` keeps every other chunk"
    )


def first_fault(files: Sequence[Path]) -> tuple[Path, ChunkCheck] | None:
    """The first damaged chunk of the MCAP files (in order), with its file; None if none."""
    for path in files:
        if path.suffix != ".mcap":
            continue
        for chunk in scan_chunks(path):
            if chunk.problem:
                return path, chunk
    return None


def check_files(bag: Path, files: Sequence[Path]) -> tuple[int, int]:
    """Check every chunk of the bag's MCAP files; BagError naming the first damaged one.
    How many chunks there are, and how many of them have a CRC."""
    chunks = with_crc = 0
    for path in files:
        if path.suffix != ".mcap":
            continue
        for chunk in scan_chunks(path):
            if chunk.problem:
                raise BagError(fault_message(bag, path.name, chunk))
            chunks += 1
            with_crc += chunk.stored_crc != 0
    return chunks, with_crc
