"""A bounded write cache: a queue between receiving messages and writing them.

The receiving thread ``put``s a pass (a batch of serialized messages per topic); one writer
thread writes the passes to the :class:`~vib_twin.bag.writer.BagWriter` (and flushes its
chunks when idle). When the cache holds ``max_messages`` or ``max_bytes``, new messages
are dropped and counted per topic (rosbag2 drops too when its cache is full);
:meth:`close` writes everything still queued and returns.

A write that fails (a full disk: :class:`~vib_twin.bag.errors.BagWriteError`, the writer has
then closed the bag with what reached its files whole) stops the thread; :attr:`error`
tells the taking thread to stop, and :meth:`close` raises it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from vib_twin.bag.metadata import QosProfile
from vib_twin.bag.writer import BagWriter

IDLE_WAIT_S = 0.1  # the writer thread's wait for new messages before it flushes chunks

Batch = tuple[str, list[int], list[bytes]]  # topic, receive stamps (ns), serialized messages


@dataclass
class CacheStats:
    dropped: dict[str, int] = field(default_factory=dict)
    peak_messages: int = 0
    peak_bytes: int = 0

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


class BatchCache:
    """The bounded write cache (see the module); passes are written with
    :meth:`BagWriter.write_pass`."""

    def __init__(
        self,
        writer: BagWriter,
        max_messages: int,
        max_bytes: int,
        on_drop: Callable[[str, CacheStats], None] | None = None,
    ) -> None:
        if max_messages <= 0 or max_bytes <= 0:
            raise ValueError(f"cache bounds must be > 0: {max_messages=}, {max_bytes=}")
        self.writer = writer
        self.max_messages = max_messages
        self.max_bytes = max_bytes
        self.stats = CacheStats()
        self._on_drop = on_drop
        self._queue: list[list[Batch]] = []  # passes, oldest first
        self._messages = 0
        self._bytes = 0
        self._cond = threading.Condition()
        self._writer_lock = threading.Lock()
        self._closing = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, msgtype: str, qos: list[QosProfile]) -> None:
        """Add a topic with the QoS profiles its publishers offer (for ``metadata.yaml``)."""
        with self._writer_lock:
            self.writer.add_topic(topic, msgtype, qos)

    def put(self, batch: list[Batch]) -> int:
        """Queue a pass of batches; the number of messages dropped (cache full)."""
        dropped_topics: list[str] = []
        dropped = 0
        kept: list[Batch] = []
        with self._cond:
            room = self.max_messages - self._messages
            room_bytes = self.max_bytes - self._bytes
            for topic, stamps, datas in batch:
                count, size = len(stamps), sum(map(len, datas))
                if count > room or size > room_bytes:
                    stamps, datas = self._fit(topic, stamps, datas, room, room_bytes)
                    dropped += count - len(stamps)
                    count, size = len(stamps), sum(map(len, datas))
                    dropped_topics.append(topic)
                    if not count:
                        continue
                kept.append((topic, stamps, datas))
                room -= count
                room_bytes -= size
            if kept:
                self._queue.append(kept)
            self._messages = self.max_messages - room
            self._bytes = self.max_bytes - room_bytes
            self.stats.peak_messages = max(self.stats.peak_messages, self._messages)
            self.stats.peak_bytes = max(self.stats.peak_bytes, self._bytes)
            self._cond.notify()
        if dropped_topics and self._on_drop is not None:
            for topic in dropped_topics:
                self._on_drop(topic, self.stats)
        return dropped

    def _fit(
        self, topic: str, stamps: list[int], datas: list[bytes], room: int, room_bytes: int
    ) -> tuple[list[int], list[bytes]]:
        """The messages that still fit, in order, each checked as it comes; the rest are
        counted as dropped."""
        kept_stamps: list[int] = []
        kept_datas: list[bytes] = []
        for stamp, data in zip(stamps, datas, strict=True):
            if room > 0 and len(data) <= room_bytes:
                kept_stamps.append(stamp)
                kept_datas.append(data)
                room -= 1
                room_bytes -= len(data)
        dropped = len(stamps) - len(kept_stamps)
        self.stats.dropped[topic] = self.stats.dropped.get(topic, 0) + dropped
        return kept_stamps, kept_datas

    @property
    def error(self) -> BaseException | None:
        """The exception that stopped the writer thread, if any."""
        return self._error

    @property
    def queued(self) -> int:
        with self._cond:
            return self._messages

    def _run(self) -> None:
        try:
            while True:
                with self._cond:
                    if not self._queue and not self._closing:
                        self._cond.wait(IDLE_WAIT_S)
                    passes, self._queue = self._queue, []
                    self._messages = self._bytes = 0
                    closing = self._closing
                with self._writer_lock:
                    for one_pass in passes:
                        self.writer.write_pass(one_pass)
                    self.writer.tick()
                if closing and not passes:
                    return
        except BaseException as exc:  # surfaced by close(); the recorder reports it
            self._error = exc

    def close(self) -> None:
        """Write what is queued, stop the thread; re-raise a write error if one happened."""
        with self._cond:
            self._closing = True
            self._cond.notify()
        self._thread.join()
        if self._error is not None:
            raise self._error
