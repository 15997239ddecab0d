"""``bag_recorder``: records topics to a rosbag2 bag, used like ``ros2 bag record``.

    bag_recorder -o BAG_DIR TOPIC [TOPIC ...]
    bag_recorder -o BAG_DIR --all [-s sqlite3] [--compress]
        [--max-duration S] [--max-size BYTES] [--max-cache-size BYTES] [--max-cache-messages N]

Messages are written as received (serialized CDR, no re-serialisation), stamped with the
receive time like rosbag2. Topics are subscribed as they appear on the graph, with the
durability their publishers offer (so latched topics are caught late too). SIGINT/SIGTERM
drain what has arrived and close the bag, writing a complete ``metadata.yaml``.

Received messages go through a bounded write cache (a queue, ``--max-cache-size`` bytes and
``--max-cache-messages``) to a writer thread; if the writer falls that far behind, new
messages are dropped and a warning gives the counts per topic. ``--max-duration`` /
``--max-size`` split the bag into ``NAME_0.mcap``, ``NAME_1.mcap`` ... like rosbag2.
MCAP chunks reach the file every ``--flush-interval`` s (0.5), so after a SIGKILL
``vib-twin bag reindex`` recovers all but about the last half second.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, cast

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from vib_twin.bag.cache import CacheStats, WriteCache
from vib_twin.bag.writer import BagWriter, Storage
from vib_twin.errors import VibTwinError
from vib_twin.nodes.common import StopFlag, log, make_executor, run_main
from vib_twin.ros_interface import message_class

DISCOVERY_PERIOD = 0.1  # s between graph scans for new topics
EXCLUDED_FROM_ALL = ("/rosout", "/parameter_events")
QUEUE_DEPTH = 10000  # per topic: 10 s at 1 kHz before the middleware would drop
DEFAULT_CACHE_BYTES = 100 * 1024 * 1024  # rosbag2's default max cache size
DEFAULT_CACHE_MESSAGES = 100_000
DEFAULT_FLUSH_INTERVAL = 0.5  # s: the most recorded data a SIGKILL can take with it
DROP_WARNING_PERIOD = 1.0  # s between warnings while messages are being dropped


class BagRecorderNode(Node):
    """Subscribes to the requested topics and writes every message to the bag."""

    def __init__(self, cache: WriteCache, topics: list[str], record_all: bool) -> None:
        super().__init__("bag_recorder")
        self.cache = cache
        self.wanted = set(topics)
        self.record_all = record_all
        self.received = 0
        self._recording: dict[str, Any] = {}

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
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=QUEUE_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        self.cache.add_topic(topic, msgtype)

        def on_message(data: bytes, info: Any) -> None:
            # Same receive clock as drain(), so each topic's bag times stay monotonic.
            self.cache.put(topic, int(info["received_timestamp"]), data)
            self.received += 1

        self._recording[topic] = self.create_subscription(
            message_class(msgtype), topic, cast(Any, on_message), qos, raw=True
        )
        log(self).info(f"recording {topic} [{msgtype}]")

    def drain(self) -> int:
        """Take every message already queued, topic by topic, without the executor.

        An executor turn costs a wait-set rebuild per message; taking straight from the
        subscription handles (what the executor does inside) is several times faster, so
        the recorder keeps up with the twins' kHz streams. Bag time is the middleware's
        receive time, as rosbag2 records.
        """
        taken = 0
        for topic, sub in self._recording.items():
            while True:
                with sub.handle:
                    item = sub.handle.take_message(sub.msg_type, True)
                if item is None:
                    break
                data, info = item
                self.cache.put(topic, int(info["received_timestamp"]), data)
                taken += 1
        self.received += taken
        return taken

    @property
    def missing(self) -> list[str]:
        return sorted(self.wanted - set(self._recording))


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="bag_recorder", description=__doc__.split("\n")[0])
    parser.add_argument("-o", "--output", required=True, type=Path, help="bag directory")
    parser.add_argument("topics", nargs="*", help="topics to record")
    parser.add_argument("-a", "--all", action="store_true", help="record every topic")
    parser.add_argument(
        "-s", "--storage", choices=[s.value for s in Storage], default=Storage.MCAP.value
    )
    parser.add_argument(
        "--compress", action="store_true", help="zstd-compress the MCAP chunks (mcap only)"
    )
    parser.add_argument(
        "--max-duration",
        type=float,
        metavar="S",
        help="split the bag: start a new file after S seconds of bag time",
    )
    parser.add_argument(
        "--max-size", type=int, metavar="BYTES", help="split the bag: new file at BYTES"
    )
    parser.add_argument(
        "--max-cache-size",
        type=int,
        default=DEFAULT_CACHE_BYTES,
        metavar="BYTES",
        help=f"write cache bound in bytes (default {DEFAULT_CACHE_BYTES})",
    )
    parser.add_argument(
        "--max-cache-messages",
        type=int,
        default=DEFAULT_CACHE_MESSAGES,
        metavar="N",
        help=f"write cache bound in messages (default {DEFAULT_CACHE_MESSAGES})",
    )
    parser.add_argument(
        "--flush-interval",
        type=float,
        default=DEFAULT_FLUSH_INTERVAL,
        metavar="S",
        help=f"close and flush MCAP chunks at least every S s (default {DEFAULT_FLUSH_INTERVAL})",
    )
    args = parser.parse_args(argv)
    if not args.topics and not args.all:
        parser.error("give topics to record or --all")
    if args.compress and args.storage != Storage.MCAP.value:
        parser.error("--compress needs -s mcap (sqlite3 has no chunk compression)")
    for name in ("max_duration", "max_size", "max_cache_size", "max_cache_messages"):
        value = getattr(args, name)
        if value is not None and value <= 0:
            parser.error(f"--{name.replace('_', '-')} {value!r}: must be > 0")
    if not args.flush_interval > 0:
        parser.error(f"--flush-interval {args.flush_interval!r}: must be > 0")
    return args


class DropWarning:
    """Warns (throttled) while the write cache drops messages, with the counts so far."""

    def __init__(self, node: Node | None = None) -> None:
        self.node = node
        self._last = -DROP_WARNING_PERIOD

    def __call__(self, topic: str, stats: CacheStats) -> None:
        now = time.monotonic()
        if self.node is None or now - self._last < DROP_WARNING_PERIOD:
            return
        self._last = now
        log(self.node).warning(drop_summary(stats))


def drop_summary(stats: CacheStats) -> str:
    per_topic = ", ".join(f"{t}: {n}" for t, n in sorted(stats.dropped.items()))
    return (
        f"write cache full (peak {stats.peak_messages} messages, {stats.peak_bytes} bytes): "
        f"dropped {stats.dropped_total} messages so far ({per_topic}); raise "
        "--max-cache-size / --max-cache-messages or record fewer topics"
    )


def _run(stop: StopFlag) -> int:
    args = _parse(remove_ros_args(sys.argv)[1:])
    writer = BagWriter(
        args.output,
        Storage(args.storage),
        compress=args.compress,
        max_duration_ns=None if args.max_duration is None else int(args.max_duration * 1e9),
        max_size_bytes=args.max_size,
        flush_interval_s=args.flush_interval,
    ).open()
    warn = DropWarning()
    cache = WriteCache(writer, args.max_cache_messages, args.max_cache_size, on_drop=warn)
    node = BagRecorderNode(cache, args.topics, args.all)
    warn.node = node
    executor = make_executor(node)
    try:
        last_scan = 0.0
        while not stop.requested:
            now = time.monotonic()
            if now - last_scan > DISCOVERY_PERIOD:
                node.discover()
                last_scan = now
                if cache.error is not None:
                    break
            if node.drain() == 0:
                executor.spin_once(timeout_sec=0.02)  # sleep until something arrives
        # Take what the middleware already holds; bounded so a flood cannot block exit.
        deadline = time.monotonic() + 0.4  # exit within a second of the signal
        while time.monotonic() < deadline:
            if node.drain() == 0:
                executor.spin_once(timeout_sec=0.05)
                if node.drain() == 0:
                    break
    finally:
        try:
            cache.close()
        except Exception as exc:
            raise VibTwinError(f"bag {args.output}: writing failed: {exc}") from exc
        finally:
            writer.close()
            executor.shutdown(timeout_sec=0.2)
            Node.destroy_node(node)
    counts = ", ".join(f"{t}: {n}" for t, n in sorted(writer.counts.items()))
    files = ", ".join(p.name for p in writer.files)
    print(f"bag_recorder: wrote {args.output} [{files}] ({counts})", file=sys.stderr)
    if cache.stats.dropped_total:
        print(f"bag_recorder: WARNING: {drop_summary(cache.stats)}", file=sys.stderr)
    if node.missing:
        print(f"bag_recorder: never saw {node.missing}", file=sys.stderr)
    return 0


def main(args: list[str] | None = None) -> None:
    sys.exit(run_main(_run, args))


if __name__ == "__main__":
    main()
