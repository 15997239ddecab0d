"""Offline runs streamed into a bag a segment at a time: memory bounded over any duration.

An hour of the yaw durability test is 36 M control periods and 119 M messages: it cannot be
built whole before it is written (the batch path of ``vib-twin simulate``), and a message
object per message (the per-message path) takes ~4x as long as this. A streamed
run yields :class:`Segment` s, each one stretch of simulation time as already-encoded CDR
rows per topic; :func:`write_stream` writes each through :class:`BagWriter` and drops it.

Split bags (``max_duration_ns``): the writer splits before the first message that would
stretch a file over the limit, but a segment is written topic by topic, so left alone each
topic would be cut at its own place. A segment is therefore written in slices at the split
instants: every file then holds every topic up to the same instant, the files a
message-by-message write in time order would make.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from vib_twin.bag.errors import BagError
from vib_twin.config import ParameterValue
from vib_twin.runs import Segment as Segment  # re-exported until the module goes (issue 14)
from vib_twin.runs import TopicBatch as TopicBatch
from vib_twin.systems.base import TopicMessage

if TYPE_CHECKING:  # the bag writer (rosbags) is loaded only when a bag is written
    from vib_twin.bag.writer import BagWriter, Storage


@dataclass
class StreamedRun:
    """A run's latched messages (written first, one by one) and its segments, made lazily."""

    leading: tuple[TopicMessage, ...]
    segments: Iterator[Segment]


@runtime_checkable
class StreamedOfflineRun(Protocol):
    """A twin that offers (some of) its offline runs as a stream; ``vib-twin simulate``
    then writes those segment by segment. None: this run is not streamed."""

    def offline_stream(
        self, values: Mapping[str, ParameterValue], segment_s: float | None = None
    ) -> StreamedRun | None: ...


class _SplitPlan:
    """Where the bag's next file begins, by the writer's rule: a file holds the stamps
    [lo, lo + max_duration), lo its earliest; the first later message opens the next."""

    def __init__(self, max_duration_ns: int | None) -> None:
        self.max_duration_ns = max_duration_ns
        self.lo: int | None = None  # the current file's earliest stamp

    def write(self, writer: BagWriter, batches: list[TopicBatch]) -> None:
        """Write the batches, sliced at the split instants they cross."""
        nexts = [0] * len(batches)

        def left() -> list[int]:
            return [i for i, b in enumerate(batches) if nexts[i] < len(b.stamp_ns)]

        while remaining := left():
            if self.lo is None:
                self.lo = min(int(batches[i].stamp_ns[nexts[i]]) for i in remaining)
            span = self.max_duration_ns
            for i in remaining:
                batch, start = batches[i], nexts[i]
                stop = len(batch.stamp_ns)
                if span is not None:
                    end = int(np.searchsorted(batch.stamp_ns, self.lo + span, side="left"))
                    stop = max(start, end)
                if stop > start:
                    stamps = batch.stamp_ns[start:stop].tolist()
                    self.lo = min(self.lo, stamps[0])
                    writer.write_batch(batch.topic, stamps, batch.datas(start, stop))
                    nexts[i] = stop
            rest = left()
            if rest:  # they open the next file, which begins at the earliest of them
                self.lo = min(int(batches[i].stamp_ns[nexts[i]]) for i in rest)

    def leading(self, stamp_ns: int) -> None:
        self.lo = stamp_ns if self.lo is None else min(self.lo, stamp_ns)


def _check_order(batch: TopicBatch) -> None:
    if len(batch.stamp_ns) > 1 and bool(np.any(np.diff(batch.stamp_ns) < 0)):
        raise BagError(f"topic {batch.topic}: a segment's stamps go backwards; cannot stream it")


def write_stream(
    path: Path,
    run: StreamedRun,
    msgtypes: Mapping[str, str],
    wanted: Collection[str],
    storage: Storage | None = None,
    compress: bool = False,
    max_duration_ns: int | None = None,
    after_segment: Callable[[Segment, BagWriter], None] | None = None,
    *,
    overwrite: bool = False,
) -> int:
    """Write ``run`` into the new bag ``path`` (the ``wanted`` topics); the message count.
    An existing bag at ``path`` is replaced only with ``overwrite``.

    The first segment is simulated before the bag directory is created, so a run that fails
    at once leaves nothing behind. ``after_segment`` is called once each segment is in the
    writer (the durability benchmark samples time and memory there)."""
    from rclpy.serialization import serialize_message

    from vib_twin.bag.writer import BagWriter, Storage

    first = next(run.segments, None)
    plan = _SplitPlan(max_duration_ns)
    storage = Storage.MCAP if storage is None else storage
    with BagWriter(
        path, storage, compress=compress, max_duration_ns=max_duration_ns, overwrite=overwrite
    ) as writer:
        for item in run.leading:
            if item.topic not in wanted:
                continue
            writer.add_topic(item.topic, msgtypes[item.topic])
            plan.leading(item.stamp_ns)
            writer.write(item.topic, item.stamp_ns, serialize_message(item.message))
        segment = first
        while segment is not None:
            batches = [b for b in segment.batches if b.topic in wanted]
            for batch in batches:
                _check_order(batch)
                writer.add_topic(batch.topic, msgtypes[batch.topic])
            plan.write(writer, batches)
            if after_segment is not None:
                after_segment(segment, writer)
            segment = next(run.segments, None)
        return sum(writer.counts.values())
