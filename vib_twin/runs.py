"""The one shape of a run: latched messages, then segments of column batches.

Every twin's offline run (``TwinSystem.run``) has this shape, and the one bag writer
(``vib_twin.bag.writer.write_run``) writes it: a :class:`Run` is its ``leading`` messages
(the latched configuration and trajectory, each a batch of one row), then
:class:`Segment` s made lazily, each one stretch of simulation time as already-encoded CDR
rows per topic, so any duration runs in the memory of one segment.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from vib_twin.ros_interface import MessageColumns

StampArray = NDArray[np.int64]


@dataclass(frozen=True)
class TopicBatch:
    """Messages of one topic, logged at ``stamp_ns`` (non-decreasing): either encoded
    already (``encoded[k]`` the CDR of message k) or as ``columns``, encoded where they are
    written (the bag writer fills them straight into its records: one pass, no copy)."""

    topic: str
    stamp_ns: StampArray
    encoded: NDArray[np.uint8] | None = None  # (n, message size)
    columns: MessageColumns | None = None

    @cached_property
    def raw(self) -> NDArray[np.uint8]:
        """The CDR of every message: row k = message k."""
        if self.encoded is not None:
            return self.encoded
        from vib_twin.bag.encode import encode_bytes

        assert self.columns is not None
        return encode_bytes(self.columns, self.topic)

    def __len__(self) -> int:
        """How many messages (encoded rows or columns)."""
        if self.encoded is not None:
            return len(self.encoded)
        assert self.columns is not None
        return len(self.columns)

    def part(self, start: int, stop: int) -> TopicBatch:
        """Messages ``start`` .. ``stop - 1``."""
        stamps = self.stamp_ns[start:stop]
        if self.columns is not None and self.encoded is None:
            from vib_twin.ros_interface import rows

            return TopicBatch(self.topic, stamps, columns=rows(self.columns, start, stop))
        return TopicBatch(self.topic, stamps, self.raw[start:stop])

    def datas(self, start: int = 0, stop: int | None = None) -> list[bytes]:
        size = self.raw.shape[1]
        blob = self.raw[start:stop].tobytes()
        return [blob[i : i + size] for i in range(0, len(blob), size)]


def one_message(topic: str, stamp_ns: int, message: Any) -> TopicBatch:
    """A batch of one message object (a latched message), serialized as rclpy does and
    padded to a multiple of 4 bytes as the middleware delivers it (a message ending in a
    string, /vib_twin/config, has 0-3 zero bytes more live), so an offline bag holds the bytes
    a live recording of the same message does."""
    from rclpy.serialization import serialize_message

    data = serialize_message(message)
    data += bytes(-len(data) % 4)
    raw = np.frombuffer(data, dtype=np.uint8).reshape(1, -1)
    return TopicBatch(topic, np.array([stamp_ns], dtype=np.int64), raw)


@dataclass(frozen=True)
class Segment:
    """One stretch of a run: a batch per topic (in the order the live run publishes them)
    and how many time steps of the run it covers."""

    batches: tuple[TopicBatch, ...]
    steps: int


@dataclass
class Run:
    """A run's latched messages (written first) and its segments, made lazily; ``seconds``,
    the simulated time they cover if known (a streamed run: the writer checks up front from
    its first segment that the whole bag fits the disk)."""

    leading: tuple[TopicBatch, ...]
    segments: Iterator[Segment]
    seconds: float | None = None
