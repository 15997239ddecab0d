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
from typing import Any

import numpy as np
from numpy.typing import NDArray

StampArray = NDArray[np.int64]


@dataclass(frozen=True)
class TopicBatch:
    """Messages of one topic: ``raw[k]`` is the CDR of the message logged at ``stamp_ns[k]``
    (stamps non-decreasing)."""

    topic: str
    stamp_ns: StampArray
    raw: NDArray[np.uint8]  # (n, message size)

    def datas(self, start: int = 0, stop: int | None = None) -> list[bytes]:
        size = self.raw.shape[1]
        blob = self.raw[start:stop].tobytes()
        return [blob[i : i + size] for i in range(0, len(blob), size)]


def one_message(topic: str, stamp_ns: int, message: Any) -> TopicBatch:
    """A batch of one message object (a latched message), serialized as rclpy does."""
    from rclpy.serialization import serialize_message

    raw = np.frombuffer(serialize_message(message), dtype=np.uint8).reshape(1, -1)
    return TopicBatch(topic, np.array([stamp_ns], dtype=np.int64), raw)


@dataclass(frozen=True)
class Segment:
    """One stretch of a run: a batch per topic (in the order the live run publishes them)
    and how many time steps of the run it covers."""

    batches: tuple[TopicBatch, ...]
    steps: int


@dataclass
class Run:
    """A run's latched messages (written first) and its segments, made lazily."""

    leading: tuple[TopicBatch, ...]
    segments: Iterator[Segment]
