"""The MCAP format's constants (https://mcap.dev/spec, profile ``ros2``), defined once for
every module that writes or reads MCAP records: the writer, the chunk checks, reindex; and
the one parser of the record framing (:func:`records`, :func:`chunk`), which the chunk checks
and reindex share."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import BinaryIO

MAGIC = b"\x89MCAP\x30\r\n"
PROFILE = "ros2"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
# a chunk is closed once its uncompressed records reach this many bytes (rosbags' size)
CHUNK_SIZE = 1 << 20
RECORD_HEAD = struct.Struct("<BQ")  # opcode, content length
# a message record: opcode, content length, channel id (u16), sequence (u32), log time (u64),
# publish time (u64), then the serialized message (both times are the log time, sequence 0)
MESSAGE_HEAD = struct.Struct("<BQHIQQ")
LOG_TIME_OFFSET, PUBLISH_TIME_OFFSET = 15, 23  # within a message record
# a chunk's content: message start and end time, uncompressed size, uncompressed CRC, then
# the compression (a length-prefixed string) and the records' stored size
CHUNK_HEAD = struct.Struct("<QQQI")


@dataclass(frozen=True)
class Record:
    """One record as its head frames it; ``body`` is shorter than ``length`` where the data
    ends inside it (a file cut short)."""

    offset: int  # of the record's head, from where the framing began (0: the file's start)
    opcode: int
    length: int  # the content length the head says
    body: bytes

    @property
    def whole(self) -> bool:
        return len(self.body) == self.length


def records(stream: BinaryIO) -> Iterator[Record]:
    """The records from the stream's position to its end, in order: a file after its magic,
    or a chunk's records. A record the end cuts short comes last, with the content there
    is; a head cut short ends them."""
    at = stream.tell()
    size = stream.seek(0, 2)
    stream.seek(at)
    while len(head := stream.read(RECORD_HEAD.size)) == RECORD_HEAD.size:
        opcode, length = RECORD_HEAD.unpack(head)
        yield Record(at, opcode, length, stream.read(min(length, size - at - len(head))))
        at += len(head) + length


@dataclass(frozen=True)
class Chunk:
    """A chunk record's content: its records as stored (compressed or not)."""

    offset: int  # of the chunk record
    records_size: int  # uncompressed
    crc: int  # CRC-32 of the uncompressed records; 0: not computed
    compression: str  # "" or "zstd"
    stored: bytes  # what there is of them where the record is cut short


def chunk(record: Record) -> Chunk:
    """The chunk of a chunk record; ValueError where its head does not parse or, in a whole
    record, its records run past the record."""
    body = record.body
    try:
        _, _, size, crc = CHUNK_HEAD.unpack_from(body)
        (name_size,) = struct.unpack_from("<I", body, CHUNK_HEAD.size)
        at = CHUNK_HEAD.size + 4 + name_size
        compression = body[CHUNK_HEAD.size + 4 : at].decode("utf8", "replace")
        (stored_size,) = struct.unpack_from("<Q", body, at)
    except struct.error:
        raise ValueError("its head is cut short") from None
    if record.whole and at + 8 + stored_size > len(body):
        raise ValueError("its records run past the chunk record")
    return Chunk(record.offset, size, crc, compression, body[at + 8 : at + 8 + stored_size])
