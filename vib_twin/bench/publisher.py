"""Load generator and bare take loop of the recorder figure (:func:`.live.recorder_figure`).

    python -m vib_twin.bench.publisher publish BAG COUNT [--rate R] [--topics T ...]
                                       [--subscribers N]
    python -m vib_twin.bench.publisher take COUNT TOPIC:TYPE ... [--start-file PATH]

``publish`` reads the serialized messages of BAG once (``vib-twin simulate`` output) and
publishes COUNT of them, cycling through them in bag order, with the raw publish that
``Publisher.publish(bytes)`` makes (no message objects, no serialization), reliable with the
recorder's queue depth, paced at R msg/s in bursts of 50 (0: as fast as it can), once every
topic has N subscribers. It prints ``publish: start`` when it begins, waits until every
subscriber acknowledged everything, then prints ``publish: COUNT messages in T s (R msg/s),
cpu C us/msg``.

``take`` is the bare ceiling of any rclpy recorder: the recorder's subscriptions (same QoS)
and its very pass (:meth:`~vib_twin.nodes.bag_recorder.BagRecorderNode.drain`: the take
from the subscription handles, the gathering, the wait set), with nothing handed on or
written. With ``--start-file`` it takes nothing until that file exists, so the publisher
fills its queues first (COUNT at most the 5000 a Fast DDS reader holds per topic): the loop
then never waits for a message and its rate is its own. It prints ``take: COUNT messages in
T s (R msg/s), received over S s (R2 msg/s), cpu P us/msg python, M us/msg middleware``:
first to last take, first to last receive stamp, and the CPU per message of the loop's
thread and of the middleware's (``dds.*``) threads.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from vib_twin.nodes.bag_recorder import (
    GATHER_BELOW,
    GATHER_FROM,
    GATHER_S,
    IDLE_WAIT,
    QUEUE_DEPTH,
    TAKE_BATCH,
)
from vib_twin.nodes.common import StopFlag, all_acked, make_executor, run_main
from vib_twin.nodes.take import Inbox
from vib_twin.ros_interface import message_class

PUBLISH_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=QUEUE_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
TAKE_QOS = PUBLISH_QOS  # what the recorder subscribes with for a volatile publisher
BURST = 50  # messages between clock reads when paced
MATCH_TIMEOUT = 30.0  # s for the subscribers to appear
SETTLE = 0.5  # s after matching, so both sides know each other
ACK_TIMEOUT = 30.0  # s for the last messages to be acknowledged
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
IDLE_TIMEOUT = 5.0  # s without a message after the first (Fast DDS resends lost ones late)


def thread_cpu(pid: int | str = "self") -> tuple[float, float]:
    """CPU seconds so far of a process: (its Python threads, the middleware's threads).

    Fast DDS names its threads ``dds.*`` (receive, events, async send); every other thread
    of a node is Python's (the main loop, a recorder's writer thread)."""
    python = middleware = 0.0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except OSError:  # the thread ended meanwhile
            continue
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2 :].split()
        seconds = (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime + stime
        if name.startswith("dds."):
            middleware += seconds
        else:
            python += seconds
    return python, middleware


def load_messages(bag: Path, topics: list[str] | None) -> list[tuple[str, str, bytes]]:
    """(topic, type, CDR) of every message in the bag's MCAP files, in file order."""
    out: list[tuple[str, str, bytes]] = []
    for file in sorted(bag.glob("*.mcap")):
        with file.open("rb") as stream:
            for schema, channel, message in make_reader(stream).iter_messages():
                if topics is not None and channel.topic not in topics:
                    continue
                name = schema.name if schema is not None else ""
                out.append((channel.topic, name, bytes(message.data)))
    if not out:
        raise SystemExit(f"publish: no messages of {topics} in {bag}")
    return out


def _publish(stop: StopFlag, args: argparse.Namespace) -> int:
    messages = load_messages(args.bag, args.topics)
    node = Node("bench_publisher")
    executor = make_executor(node)
    publishers: dict[str, Any] = {}
    for topic, msgtype, _ in messages:
        if topic not in publishers:
            publishers[topic] = node.create_publisher(message_class(msgtype), topic, PUBLISH_QOS)
    # the raw publish of rclpy's C extension, as Publisher.publish(bytes) calls it
    plan = [(publishers[t].handle, _raw(publishers[t]), data) for t, _, data in messages]
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT
        while any(node.count_subscribers(t) < args.subscribers for t in publishers):
            if stop.requested or time.monotonic() > deadline:
                print(f"publish: fewer than {args.subscribers} subscribers", file=sys.stderr)
                return 2
            executor.spin_once(timeout_sec=0.02)
        settle = time.monotonic() + SETTLE
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.02)
        count, rate, n = args.count, args.rate, len(plan)
        print("publish: start", flush=True)
        sent = 0
        cpu = time.process_time()
        start = time.perf_counter()
        while sent < count and not stop.requested:
            due = count
            if rate > 0:
                due = min(count, int((time.perf_counter() - start) * rate) + BURST)
                if due <= sent:
                    time.sleep(min(0.001, (sent - due + 1) / rate))
                    continue
            for k in range(sent, due):
                handle, publish_raw, data = plan[k % n]
                with handle:
                    publish_raw(data)
            sent = due
        wall = time.perf_counter() - start
        cpu = time.process_time() - cpu
        acked = all_acked(list(publishers.values()), ACK_TIMEOUT)
        print(
            f"publish: {sent} messages in {wall:.4f} s ({sent / max(wall, 1e-9):.0f} msg/s), "
            f"cpu {cpu * 1e6 / max(sent, 1):.2f} us/msg{'' if acked else ' NOT ACKED'}",
            flush=True,
        )
        return 0 if acked and sent == count else 1
    finally:
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()


def _raw(publisher: Any) -> Any:
    return publisher._Publisher__publisher.publish_raw


def _take(stop: StopFlag, args: argparse.Namespace) -> int:
    node = Node("bench_take")
    inbox = Inbox(node)
    for spec in args.topics:
        topic, _, msgtype = spec.partition(":")
        inbox.add(
            node.create_subscription(
                message_class(msgtype), topic, lambda *_: None, TAKE_QOS, raw=True
            )
        )
    taken = 0
    first = last = 0.0
    cpu_first = cpu_last = (0.0, 0.0)
    first_received = last_received = 0
    try:
        # no executor turns: they would take (and drop) the messages meant for the loop
        while args.start_file is not None and not args.start_file.exists():
            if stop.requested:
                return 1
            time.sleep(0.005)
        idle_since = time.monotonic()
        while taken < args.count and not stop.requested:
            # the recorder's pass (BagRecorderNode.drain), nothing handed on or written
            got = 0
            now = time.perf_counter()
            cpu_now = _take_cpu() if not taken else cpu_first
            for index in range(len(args.topics)):
                stamps, _ = inbox.take_queued(index, TAKE_BATCH)
                if stamps:
                    got += len(stamps)
                    first_received = min(stamps[0], first_received or stamps[0])
                    last_received = max(stamps[-1], last_received)
            if got:
                if not taken:
                    first, cpu_first = now, cpu_now
                taken += got
                last = time.perf_counter()
                idle_since = time.monotonic()
                if GATHER_FROM <= got < GATHER_BELOW:
                    time.sleep(GATHER_S)
                continue
            if time.monotonic() - idle_since > (IDLE_TIMEOUT if taken else MATCH_TIMEOUT):
                break
            inbox.wait(IDLE_WAIT)
        cpu_last = _take_cpu()  # idle since the last take, if it timed out
        wall = last - first
        span = (last_received - first_received) * 1e-9
        per = 1e6 / max(taken, 1)
        print(
            f"take: {taken} messages in {wall:.4f} s ({taken / max(wall, 1e-9):.0f} msg/s), "
            f"received over {span:.4f} s ({taken / max(span, 1e-9):.0f} msg/s), cpu "
            f"{(cpu_last[0] - cpu_first[0]) * per:.2f} us/msg python, "
            f"{(cpu_last[1] - cpu_first[1]) * per:.2f} us/msg middleware",
            flush=True,
        )
        return 0 if taken == args.count else 1
    finally:
        node.destroy_node()


def _take_cpu() -> tuple[float, float]:
    """(this thread's CPU, the middleware threads' CPU): the take loop is the one Python
    thread, and thread_time resolves it finer than /proc's clock ticks."""
    return time.thread_time(), thread_cpu()[1]


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m vib_twin.bench.publisher")
    sub = parser.add_subparsers(dest="mode", required=True)
    pub = sub.add_parser("publish")
    pub.add_argument("bag", type=Path)
    pub.add_argument("count", type=int)
    pub.add_argument("--rate", type=float, default=0.0, help="msg/s, 0: as fast as possible")
    pub.add_argument("--topics", nargs="+")
    pub.add_argument("--subscribers", type=int, default=1)
    take = sub.add_parser("take")
    take.add_argument("count", type=int)
    take.add_argument("topics", nargs="+", metavar="TOPIC:TYPE")
    take.add_argument("--start-file", type=Path)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = _parse(sys.argv[1:] if argv is None else argv)
    body = _publish if args.mode == "publish" else _take
    sys.exit(run_main(lambda stop: body(stop, args), []))


if __name__ == "__main__":
    main()
