"""``bag_recorder``: records topics to a rosbag2 bag, used like ``ros2 bag record``.

    bag_recorder -o BAG_DIR TOPIC [TOPIC ...]
    bag_recorder -o BAG_DIR --all [-s sqlite3] [--compress] [--force]
        [--max-duration S] [--max-size BYTES] [--max-cache-size BYTES] [--max-cache-messages N]

Messages are written as received (serialized CDR, no re-serialisation), stamped with the
receive time like rosbag2. Topics are subscribed as they appear on the graph, with the
durability their publishers offer (so latched topics are caught late too). SIGINT/SIGTERM
drain what has arrived and close the bag, writing a complete ``metadata.yaml``. An existing
BAG_DIR is refused unless ``--force`` (and then replaced only if it is a bag directory).

If writing fails (a full disk, a quota, a file size limit, an I/O error), recording stops:
the bag is closed holding every message that reached its file whole (see
:mod:`vib_twin.bag.writer`), one ``bag_recorder: error:`` line says what it holds and what
to do, and the exit status is 1.

Messages reach the writer thread through a bounded write cache (``--max-cache-size``,
``--max-cache-messages``; drops are counted and warned about), taken in passes straight from
the subscription handles (:mod:`vib_twin.nodes.take`, ``drain``; why passes gather: the
``GATHER_*`` note below). Splitting, flushing and the options: README, "Using it".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, cast

from rclpy.qos import DurabilityPolicy

from vib_twin.bag.cache import Batch, BatchCache, CacheStats
from vib_twin.bag.errors import BagWriteError
from vib_twin.bag.metadata import qos_profile
from vib_twin.bag.writer import (
    MIN_SPLIT_BYTES,
    MIN_SPLIT_S,
    BagWriter,
    Storage,
    split_duration_ns,
    split_size,
)
from vib_twin.errors import VibTwinError
from vib_twin.nodes.common import LiveNode, StopFlag, log, run_node
from vib_twin.nodes.node_help import NodeInterface, NodeTopic, summary_line
from vib_twin.nodes.ros_args import read_ros_args, split_ros_args, topic_name
from vib_twin.nodes.take import Inbox
from vib_twin.ros_interface import message_class, reliable_qos

DISCOVERY_PERIOD = 0.1  # s between graph scans for new topics
EXCLUDED_FROM_ALL = ("/rosout", "/parameter_events")
QUEUE_DEPTH = 10000  # per topic: 10 s at 1 kHz before the middleware would drop
DEFAULT_CACHE_BYTES = 100 * 1024 * 1024  # rosbag2's default max cache size
DEFAULT_CACHE_MESSAGES = 100_000
DEFAULT_FLUSH_INTERVAL = 0.5  # s: the most recorded data a SIGKILL can take with it
DROP_WARNING_PERIOD = 1.0  # s between warnings while messages are being dropped
WRITE_FAILED = 1  # exit status when writing failed part-way (2: bad input)
TAKE_BATCH = 1000  # messages of one topic per pass at most, so every topic gets its turn
IDLE_WAIT = 0.02  # s the recorder sleeps on its subscriptions when nothing is queued
# After a pass that found GATHER_FROM to GATHER_BELOW messages, let GATHER_S more arrive
# before the next: every pass and every batch costs a fixed overhead (a take that finds
# nothing per topic, a cache operation, a writer wake-up, a write call per topic), so at
# tens of kHz passes of a few messages each cost several times the messages themselves
# (measured at 20-40 kHz: 18-30 us of CPU a message without, 5-7 us with). It adds latency
# only (the middleware queues thousands per topic meanwhile), never lowers throughput: a
# pass of n messages then a pause keeps up with R msg/s as long as R x (cost of one
# message) < 1. Smaller passes (a sample of a twin at 1 kHz: 5 messages) are taken as they
# come, as before: gathering there saves little, and with a SCHED_FIFO publisher on a
# loaded 2-core machine it coincided with 0.1-0.7 s stalls of the middleware's delivery.
GATHER_FROM = 16
GATHER_BELOW = 256
GATHER_S = 0.002


class BagRecorderNode(LiveNode):
    """Subscribes to the requested topics and writes every message to the bag."""

    def __init__(self, args: argparse.Namespace, writer: BagWriter) -> None:
        super().__init__("bag_recorder")
        self.output = args.output
        self.writer = writer
        self._last_drop_warning = -DROP_WARNING_PERIOD
        self.cache = BatchCache(
            writer, args.max_cache_messages, args.max_cache_size, on_drop=self.warn_dropping
        )
        self.wanted = set(args.topics)
        self.record_all = args.all
        self._recording: dict[str, Any] = {}
        self.inbox = Inbox(self)
        self._taken_topics: list[str] = []  # in the inbox's order

    def warn_dropping(self, topic: str, stats: CacheStats) -> None:
        """While the write cache drops messages: the counts so far, once a period at most."""
        now = time.monotonic()
        if now - self._last_drop_warning >= DROP_WARNING_PERIOD:
            self._last_drop_warning = now
            log(self).warning(drop_summary(stats))

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recording:
                continue
            if self.record_all:
                if topic in EXCLUDED_FROM_ALL:
                    continue
            elif topic not in self.wanted:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._subscribe(topic, types[0], publishers)

    def _subscribe(self, topic: str, msgtype: str, publishers: list[Any]) -> None:
        latched = all(
            p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
        )
        qos = reliable_qos(
            QUEUE_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
        )
        self.cache.add_topic(topic, msgtype, [qos_profile(p.qos_profile) for p in publishers])

        def on_message(data: bytes, info: Any) -> None:
            # an executor turn took it (services are spun now and then): same path
            self.cache.put([(topic, [int(info["received_timestamp"])], [data])])

        sub = self.create_subscription(
            message_class(msgtype), topic, cast(Any, on_message), qos, raw=True
        )
        self._recording[topic] = sub
        self.inbox.add(sub)
        self._taken_topics.append(topic)
        log(self).info(f"recording {topic} [{msgtype}]")

    def drain(self) -> int:
        """Take every message already queued, topic by topic, without the executor, and
        hand them to the writer thread in one cache operation.

        An executor turn costs a wait-set rebuild per message; taking straight from the
        subscription handles (what the executor does inside) is several times faster, so
        the recorder keeps up with the twins' kHz streams. Bag time is the middleware's
        receive time, as rosbag2 records.
        """
        batch: list[Batch] = []
        taken = 0
        for index, topic in enumerate(self._taken_topics):
            stamps, datas = self.inbox.take_queued(index, TAKE_BATCH)
            if stamps:
                batch.append((topic, stamps, datas))
                taken += len(stamps)
        if batch:
            self.cache.put(batch)
        return taken

    @property
    def missing(self) -> list[str]:
        return sorted(self.wanted - set(self._recording))

    def record(self, executor: Any, stop: StopFlag) -> None:
        """Record until a signal (then take what the middleware already holds) or until the
        writer thread fails (checked with every graph scan)."""
        last_scan = 0.0
        while not stop.requested:
            now = time.monotonic()
            if now - last_scan > DISCOVERY_PERIOD:
                if self.cache.error is not None:
                    return
                self.discover()
                executor.spin_once(timeout_sec=0.0)  # the node's services
                last_scan = now
            taken = self.drain()
            if taken == 0:
                self.inbox.wait(IDLE_WAIT)  # sleep until something arrives
            elif GATHER_FROM <= taken < GATHER_BELOW:
                time.sleep(GATHER_S)
        # Take what the middleware already holds; bounded so a flood cannot block exit.
        deadline = time.monotonic() + 0.4  # exit within a second of the signal
        while time.monotonic() < deadline and self.cache.error is None:
            if self.drain() == 0:
                self.inbox.wait(0.05)
                if self.drain() == 0:
                    break

    def run(self, executor: Any, stop: StopFlag) -> int:
        failure: BagWriteError | None = None
        try:
            self.record(executor, stop)
        except BagWriteError as exc:  # adding a topic (sqlite3 commits it) failed
            failure = exc
        finally:
            try:
                self.cache.close()
            except BagWriteError as exc:  # the writer thread's: the bag holds what was kept
                failure = failure or exc
            except Exception as exc:
                raise VibTwinError(f"bag {self.output}: writing failed: {exc}") from exc
            finally:
                # an exception on its way out marks the bag cut short (after a failed
                # write there is nothing to do: the writer closed the bag)
                self.writer.close(sys.exc_info()[1])
        if failure is not None:
            print(f"bag_recorder: error: {failure}", file=sys.stderr)
            return WRITE_FAILED
        writer = self.writer
        counts = ", ".join(f"{t}: {n}" for t, n in sorted(writer.counts.items()))
        files = ", ".join(p.name for p in writer.files)
        print(f"bag_recorder: wrote {self.output} [{files}] ({counts})", file=sys.stderr)
        if self.cache.stats.dropped_total:
            print(f"bag_recorder: WARNING: {drop_summary(self.cache.stats)}", file=sys.stderr)
        if self.missing:
            print(f"bag_recorder: never saw {self.missing}", file=sys.stderr)
        return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bag_recorder", description=summary_line(__doc__))
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=Path,
        help="bag directory (refused if it exists, unless --force)",
    )
    parser.add_argument("topics", nargs="*", help="topics to record")
    parser.add_argument(
        "-a",
        "--all",
        action="store_true",
        help=f"record every topic but {', '.join(EXCLUDED_FROM_ALL)}, also those that appear later",
    )
    parser.add_argument(
        "-s",
        "--storage",
        choices=[s.value for s in Storage],
        default=Storage.MCAP.value,
        help=f"storage plugin (default {Storage.MCAP.value})",
    )
    parser.add_argument(
        "--compress", action="store_true", help="zstd-compress the MCAP chunks (mcap only)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace an existing output bag (only a bag directory is ever replaced)",
    )
    parser.add_argument(
        "--max-duration",
        type=float,
        metavar="S",
        help=f"split the bag: start a new file after S s of bag time, >= {MIN_SPLIT_S:g} "
        "(default: no split)",
    )
    parser.add_argument(
        "--max-size",
        type=int,
        metavar="BYTES",
        help=f"split the bag: a new file at BYTES bytes, >= {MIN_SPLIT_BYTES} (1 MiB; "
        "default: no split)",
    )
    parser.add_argument(
        "--max-cache-size",
        type=int,
        default=DEFAULT_CACHE_BYTES,
        metavar="BYTES",
        help=f"write cache bound in bytes, > 0 (default {DEFAULT_CACHE_BYTES})",
    )
    parser.add_argument(
        "--max-cache-messages",
        type=int,
        default=DEFAULT_CACHE_MESSAGES,
        metavar="N",
        help=f"write cache bound in messages, > 0 (default {DEFAULT_CACHE_MESSAGES})",
    )
    parser.add_argument(
        "--flush-interval",
        type=float,
        default=DEFAULT_FLUSH_INTERVAL,
        metavar="S",
        help=f"close and flush MCAP chunks at least every S s, > 0 "
        f"(default {DEFAULT_FLUSH_INTERVAL:g} s)",
    )
    return parser


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.topics and not args.all:
        parser.error("give topics to record or --all")
    if args.compress and args.storage != Storage.MCAP.value:
        parser.error("--compress needs -s mcap (sqlite3 has no chunk compression)")
    # the shortest splits, as vib-twin simulate's: one line, exit 2, nothing written yet
    args.max_duration_ns = split_duration_ns("--max-duration", args.max_duration)
    split_size("--max-size", args.max_size)
    for name in ("max_cache_size", "max_cache_messages"):
        value = getattr(args, name)
        if value <= 0:
            parser.error(f"--{name.replace('_', '-')} {value!r}: must be > 0")
    if not args.flush_interval > 0:
        parser.error(f"--flush-interval {args.flush_interval!r}: must be > 0")
    return args


def drop_summary(stats: CacheStats) -> str:
    per_topic = ", ".join(f"{t}: {n}" for t, n in sorted(stats.dropped.items()))
    return (
        f"write cache full (peak {stats.peak_messages} messages, {stats.peak_bytes} bytes): "
        f"dropped {stats.dropped_total} messages so far ({per_topic}); raise "
        "--max-cache-size / --max-cache-messages or record fewer topics"
    )


def _build(argv: list[str]) -> BagRecorderNode:
    own, ros = split_ros_args(argv)
    args = _parse(own)
    # refused at once, not waited for; relative names as the node resolves them
    node = read_ros_args(ros, "bag_recorder").node
    args.topics = [topic_name(t, "bag_recorder", node) for t in args.topics]
    writer = BagWriter(
        args.output,
        Storage(args.storage),
        compress=args.compress,
        max_duration_ns=args.max_duration_ns,
        max_size_bytes=args.max_size,
        flush_interval_s=args.flush_interval,
        overwrite=args.force,
    ).open()
    return BagRecorderNode(args, writer)


INTERFACE = NodeInterface(
    executable="bag_recorder",
    summary=__doc__,
    options=build_parser,
    subscribes=[
        NodeTopic(
            "each TOPIC given, or every topic with --all",
            "the type its publishers offer",
            note=f"subscribed as it appears on the graph; reliable, keep last {QUEUE_DEPTH}, "
            "transient-local where all its publishers are (a latched message is caught late)",
        )
    ],
)


def main(args: list[str] | None = None) -> None:
    run_node(INTERFACE, _build, args)


if __name__ == "__main__":
    main()
