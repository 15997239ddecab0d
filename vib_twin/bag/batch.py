"""The batch path of ``vib-twin simulate``: a whole offline run into a bag in one go.

A run given as columns (:class:`vib_twin.ros_interface.SampleColumns`: every topic one
message per sample) is encoded column by column (:mod:`vib_twin.bag.encode`) straight into
a (samples, row) byte array whose row k is the MCAP message records of sample k in topic
order, record framing included, one chunk's rows (~1 MiB) at a time; such a block is the
data of one chunk of the file (:mod:`vib_twin.bag.mcap_file`). The single messages
before the samples (the latched ``/vib_twin/config``) are written first, one by one. The
bag holds the messages, order and log times :class:`~vib_twin.bag.writer.BagWriter` writes
on the per-message path, with the same ``metadata.yaml`` (tested).

sqlite3 has no bulk form of the kind: there the encoded rows go through ``BagWriter`` one
message at a time (still without building message objects).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vib_twin.bag import metadata
from vib_twin.bag.encode import encode_bytes, fill, layout_of, template
from vib_twin.bag.errors import BagError, BagWriteError
from vib_twin.bag.mcap_file import (
    CHUNK_SIZE,
    LOG_TIME_OFFSET,
    MESSAGE_HEAD_SIZE,
    PUBLISH_TIME_OFFSET,
    McapBulkWriter,
    RecordBlock,
    message_head,
)
from vib_twin.bag.writer import (
    EXTENSIONS,
    BagWriter,
    Storage,
    check_output,
    new_bag_directory,
    no_space,
    typestore,
)
from vib_twin.ros_interface import SampleColumns


@dataclass(frozen=True)
class SerializedMessage:
    """One message already in CDR, logged at ``log_time_ns``."""

    topic: str
    log_time_ns: int
    data: bytes


def _check(
    leading: Sequence[SerializedMessage], samples: SampleColumns, msgtypes: Mapping[str, str]
) -> None:
    """Refuse what cannot be written before the bag directory exists."""
    for topic, columns in samples.topics:
        if msgtypes.get(topic) != columns.msgtype:
            raise BagError(
                f"topic {topic}: columns of {columns.msgtype} for a topic of type "
                f"{msgtypes.get(topic)!r}"
            )
    known = typestore().fielddefs
    for message in leading:
        msgtype = msgtypes.get(message.topic)
        if msgtype is None or msgtype not in known:
            raise BagError(
                f"topic {message.topic}: message type {msgtype!r} is unknown to the ROS 2 "
                "Jazzy typestore; cannot record it"
            )
    if len(samples) and int(samples.stamp_ns.min()) < 0:
        raise BagError(
            f"sample stamps from {int(samples.stamp_ns.min())} ns: a bag's log times "
            "cannot be negative"
        )


class SampleRecords:
    """The MCAP message records of every sample, made a block of rows at a time: row k is
    sample k, one record per topic in order, each a message record head and its CDR."""

    def __init__(self, samples: SampleColumns, channel_ids: Sequence[int]) -> None:
        self.samples = samples
        names: list[str] = []
        formats: list[object] = []
        offsets: list[int] = []
        parts: list[NDArray[np.uint8]] = []
        records: list[tuple[int, int]] = []
        size = 0
        for i, ((_, columns), channel_id) in enumerate(
            zip(samples.topics, channel_ids, strict=True)
        ):
            layout = layout_of(columns)
            parts.append(np.frombuffer(message_head(channel_id, layout.size), dtype=np.uint8))
            parts.append(template(columns, layout))
            names += [f"log_time_{i}", f"publish_time_{i}", f"message_{i}"]
            formats += ["<u8", "<u8", layout.dtype]
            offsets += [
                size + LOG_TIME_OFFSET,
                size + PUBLISH_TIME_OFFSET,
                size + MESSAGE_HEAD_SIZE,
            ]
            records.append((channel_id, size))
            size += MESSAGE_HEAD_SIZE + layout.size
        self.row_size = size
        self.records = tuple(records)
        self.template = np.concatenate(parts) if parts else np.zeros(0, dtype=np.uint8)
        self.row = np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": size}
        )

    def block(self, start: int, stop: int, out: NDArray[np.uint8] | None = None) -> RecordBlock:
        """Rows ``start`` to ``stop`` (into ``out``'s first rows when given)."""
        n = stop - start
        data = np.empty((n, self.row_size), dtype=np.uint8) if out is None else out[:n]
        data[:] = self.template
        table = data.view(self.row).reshape(n)
        part = slice(start, stop)
        stamps = self.samples.stamp_ns[part]
        for i, (topic, columns) in enumerate(self.samples.topics):
            table[f"log_time_{i}"] = stamps
            table[f"publish_time_{i}"] = stamps
            fill(table[f"message_{i}"], columns, topic, part)
        return RecordBlock(data, stamps, self.records)


def write_run(
    path: Path,
    leading: Sequence[SerializedMessage],
    samples: SampleColumns,
    msgtypes: Mapping[str, str],
    storage: Storage = Storage.MCAP,
    compress: bool = False,
    *,
    overwrite: bool = False,
) -> int:
    """Write ``leading`` then every sample into the new bag ``path``; the message count.

    An existing ``path`` is refused unless ``overwrite`` and it is a bag directory, which
    is then removed once the new bag's file has been created."""
    _check(leading, samples, msgtypes)
    if storage is not Storage.MCAP:
        return _write_per_message(path, leading, samples, msgtypes, storage, compress, overwrite)
    path = Path(path)
    check_output(path, overwrite)
    with new_bag_directory(path, overwrite):
        writer = McapBulkWriter(path / f"{path.name}{EXTENSIONS[Storage.MCAP]}", compress)
    try:
        channels: dict[str, int] = {}
        for message in leading:
            if message.topic not in channels:
                channels[message.topic] = writer.add_channel(message.topic, msgtypes[message.topic])
            writer.write_message(channels[message.topic], message.log_time_ns, message.data)
        if len(samples) and samples.topics:
            for topic, columns in samples.topics:
                if topic not in channels:
                    channels[topic] = writer.add_channel(topic, columns.msgtype)
            records = SampleRecords(samples, [channels[topic] for topic, _ in samples.topics])
            # one chunk's rows at a time through one buffer: ~1 MiB that stays in cache and
            # is paged in once (the cab run: 4 ms, against 9-25 ms for one 19 MB array)
            most = max(1, -(-CHUNK_SIZE // records.row_size))  # rows of an empty chunk
            buffer = np.empty((most, records.row_size), dtype=np.uint8)
            k = 0
            while k < len(samples):
                take = min(len(samples) - k, writer.rows_to_fill_chunk(records.row_size))
                writer.write_block(records.block(k, k + take, buffer))
                k += take
        described = writer.close()
        metadata.write(path, [described], Storage.MCAP.value)
    except OSError as exc:
        writer.abort()
        raise _write_failed(path, writer.path, exc, sum(writer.counts.values())) from exc
    except BaseException:
        writer.abort()
        raise
    return described.message_count


def _write_failed(bag: Path, file: Path, exc: OSError, written: int) -> BagWriteError:
    """An offline run is made again in seconds: say so, and how to keep what was written."""
    what = "no space left writing" if no_space(exc) else "cannot write"
    error = str(exc) if exc.filename is None else f"[Errno {exc.errno}] {exc.strerror}"
    return BagWriteError(
        f"bag {bag}: {what} {file} ({error}): writing stopped after {written} messages; the "
        f"bag is incomplete (no {metadata.METADATA_FILE}): free space and run again, or run "
        f"`vib-twin bag reindex {bag}` to keep its complete chunks",
        0,
        written,
    )


def _write_per_message(
    path: Path,
    leading: Sequence[SerializedMessage],
    samples: SampleColumns,
    msgtypes: Mapping[str, str],
    storage: Storage,
    compress: bool,
    overwrite: bool,
) -> int:
    count = 0
    with BagWriter(path, storage, compress=compress, overwrite=overwrite) as writer:
        for message in leading:
            writer.add_topic(message.topic, msgtypes[message.topic])
            writer.write(message.topic, message.log_time_ns, message.data)
            count += 1
        n = len(samples)
        if not n:
            return count
        encoded = []
        for topic, columns in samples.topics:
            writer.add_topic(topic, columns.msgtype)
            encoded.append((topic, encode_bytes(columns, topic)))
        for k, ns in enumerate(samples.stamp_ns.tolist()):
            for topic, raw in encoded:
                writer.write(topic, ns, raw[k].tobytes())
        count += n * len(encoded)
    return count
