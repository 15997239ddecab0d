"""The MCAP format's constants (https://mcap.dev/spec, profile ``ros2``), defined once for
every module that writes or reads MCAP records: the writer, the chunk checks, reindex."""

from __future__ import annotations

import struct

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
