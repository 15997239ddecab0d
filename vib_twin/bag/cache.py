"""A bounded write cache: a queue between receiving messages and writing them.

The receiving thread ``put``s serialized messages; one writer thread takes them in batches
and writes them to the :class:`~vib_twin.bag.writer.BagWriter` (and flushes its chunks when
idle). When the cache holds ``max_messages`` or ``max_bytes``, new messages are dropped and
counted per topic (rosbag2 drops too when its cache is full); :meth:`close` writes
everything still queued and returns.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from vib_twin.bag.writer import BagWriter

IDLE_WAIT_S = 0.1  # the writer thread's wait for new messages before it flushes chunks


@dataclass
class CacheStats:
    dropped: dict[str, int] = field(default_factory=dict)
    peak_messages: int = 0
    peak_bytes: int = 0

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


class WriteCache:
    """Thread-safe bounded queue in front of a BagWriter; the writer's only user."""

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
        self._queue: deque[tuple[str, int, bytes]] = deque()
        self._bytes = 0
        self._cond = threading.Condition()
        self._writer_lock = threading.Lock()
        self._closing = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, msgtype: str) -> None:
        with self._writer_lock:
            self.writer.add_topic(topic, msgtype)

    def put(self, topic: str, timestamp_ns: int, data: bytes) -> bool:
        """Queue one message; False (and counted) when the cache is full."""
        size = len(data)
        with self._cond:
            if len(self._queue) >= self.max_messages or self._bytes + size > self.max_bytes:
                self.stats.dropped[topic] = self.stats.dropped.get(topic, 0) + 1
                dropped = True
            else:
                self._queue.append((topic, timestamp_ns, data))
                self._bytes += size
                self.stats.peak_messages = max(self.stats.peak_messages, len(self._queue))
                self.stats.peak_bytes = max(self.stats.peak_bytes, self._bytes)
                self._cond.notify()
                dropped = False
        if dropped and self._on_drop is not None:
            self._on_drop(topic, self.stats)
        return not dropped

    @property
    def error(self) -> BaseException | None:
        """The exception that stopped the writer thread, if any."""
        return self._error

    @property
    def queued(self) -> int:
        with self._cond:
            return len(self._queue)

    def _run(self) -> None:
        try:
            while True:
                with self._cond:
                    if not self._queue and not self._closing:
                        self._cond.wait(IDLE_WAIT_S)
                    batch = list(self._queue)
                    self._queue.clear()
                    self._bytes = 0
                    closing = self._closing
                with self._writer_lock:
                    for topic, stamp, data in batch:
                        self.writer.write(topic, stamp, data)
                    self.writer.tick()
                if closing and not batch:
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
