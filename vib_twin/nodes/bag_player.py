"""``bag_player``: replays a rosbag2 bag on ROS 2 topics, used like ``ros2 bag play``.

    bag_player BAG [--rate R] [--loop] [--start-offset S] [--topics T ...]
               [--remap OLD:=NEW ...] [--clock-rate HZ] [--discovery-settle S]
               [--wait-for-subscribers N] [--wait-timeout S]

The recorded bytes go out at their bag time: message k is due (t_k - t_0 - S) / R of wall
time after the start, and a late loop catches up, never drops. /clock is the player's
(monotonic across ``--loop``: each repetition is offset by the played span); ``~/pause``
holds the schedule and /clock. What it waits for before playing, and why: README, "Replay".
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from rclpy.qos import QoSProfile
from rosbags.interfaces import Connection, ConnectionExtRosbag2, QosDurability
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from vib_twin.bag.reader import Bag
from vib_twin.errors import VibTwinError
from vib_twin.nodes.common import (
    LiveNode,
    StopFlag,
    all_acked,
    log,
    run_node,
    wait_for_matches,
    wait_for_subscribers,
)
from vib_twin.nodes.node_help import NodeInterface, NodeTopic, describe_qos, summary_line
from vib_twin.nodes.ros_args import split_ros_args, topic_name
from vib_twin.ros_interface import LATCHED_QOS, SENSOR_QOS, clock_message, message_class

CLOCK_TOPIC = "/clock"
PLAYER_NODE = "/bag_player"  # relative topic names are resolved as its node does
SPIN_PERIOD = 0.02  # s: longest time between executor turns (the pause service answers)
PAUSED_SPIN = 0.05  # s: executor timeout while paused
ACK_TIMEOUT = 5.0  # s: at the end, wait this long for the subscribers' acknowledgements
# s of discovery before play, so that a subscriber running before the player is matched
# first. Fast DDS announces a participant every 3 s (leaseDuration_announcementperiod): the
# player may hear of a running one only at its next announcement, then the endpoints follow.
DISCOVERY_SETTLE = 3.5


class PlayError(VibTwinError):
    """Bad command line or bag for the player; the message names the argument."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, status 2 (run_main)
        raise PlayError(f"{message} (see bag_player --help)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bag_player", description=summary_line(__doc__))
    parser.add_argument("bag", type=Path, help="rosbag2 bag directory (MCAP or sqlite3)")
    parser.add_argument(
        "--rate", type=str, default="1", metavar="R", help="speed factor > 0 (default 1)"
    )
    parser.add_argument(
        "--loop", action="store_true", help="repeat until SIGINT/SIGTERM; /clock goes on"
    )
    parser.add_argument(
        "--start-offset",
        type=str,
        default="0",
        metavar="S",
        help="s of bag time to skip, >= 0 (default 0)",
    )
    parser.add_argument(
        "--topics", nargs="+", default=None, metavar="T", help="play only these bag topics"
    )
    parser.add_argument(
        "--remap", nargs="+", default=[], metavar="OLD:=NEW", help="publish bag topic OLD as NEW"
    )
    parser.add_argument(
        "--clock-rate",
        type=str,
        default="100",
        metavar="HZ",
        help="/clock ticks per s of bag time, > 0 (default 100 Hz)",
    )
    parser.add_argument(
        "--discovery-settle",
        type=str,
        default=f"{DISCOVERY_SETTLE:g}",
        metavar="S",
        help=f"s to let discovery find the subscribers already running, >= 0 (default "
        f"{DISCOVERY_SETTLE:g} s); each one found is matched by its publisher before play",
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=str,
        default="0",
        metavar="N",
        help="then also wait until every played topic has N subscribers, an integer >= 0 "
        "(default 0), e.g. a recorder started after the player",
    )
    parser.add_argument(
        "--wait-timeout",
        type=str,
        default="10",
        metavar="S",
        help="s each wait for subscribers may last, > 0 (default 10 s)",
    )
    return parser


def _number(name: str, text: str, valid: str, ok: Any, kind: type = float) -> Any:
    try:
        value = kind(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value) or not ok(value):
        raise PlayError(f"{name} = {text!r}: must be {valid}")
    return value


def _remaps(items: list[str], bag_topics: list[str]) -> dict[str, str]:
    remaps: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(":=")
        if not sep:
            raise PlayError(f"--remap {item!r}: must be OLD:=NEW, e.g. /seat/imu:=/replay/seat/imu")
        old, new = (topic_name(t, f"--remap {item!r}", PLAYER_NODE) for t in (old, new))
        if old not in bag_topics:
            raise PlayError(f"--remap {item!r}: the bag has no topic {old}; it has {bag_topics}")
        remaps[old] = new
    return remaps


@dataclass(frozen=True)
class PlayPlan:
    """What to play: the bag's selected connections, their output names and the span."""

    connections: list[Connection]
    output: dict[str, str]  # bag topic -> published topic
    first_ns: int  # t_0 + offset: the bag time playback starts at
    span_ns: int  # bag time one repetition covers (the loop offset)


def playback_qos(connection: Connection) -> QoSProfile:
    """Transient-local depth 1 where every recorded publisher was (the bag's
    ``offered_qos_profiles``); else SENSOR_QOS, also for a topic recorded without profiles
    (older bags), as rosbag2's player falls back to the default, volatile QoS."""
    ext = connection.ext
    offered = ext.offered_qos_profiles if isinstance(ext, ConnectionExtRosbag2) else []
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return LATCHED_QOS if latched else SENSOR_QOS


class BagPlayerNode(LiveNode):
    """Publishes the plan's messages and /clock on schedule; ``~/pause`` holds it."""

    def __init__(self, bag: Bag, plan: PlayPlan, args: argparse.Namespace) -> None:
        super().__init__("bag_player")
        self.bag = bag
        self.plan = plan
        self.args = args  # its numbers checked (_build)
        self.played = sorted(plan.output[t] for t in {c.topic for c in plan.connections})
        self.tick_ns = max(1, round(1e9 / args.clock_rate))
        # the clock offset per repetition; never 0, so a one-instant bag cannot loop hot
        self.loop_span_ns = max(plan.span_ns, self.tick_ns)
        self.publishers_by_topic: dict[str, Any] = {}
        for conn in plan.connections:
            if conn.topic not in self.publishers_by_topic:
                self.publishers_by_topic[conn.topic] = self.create_publisher(
                    message_class(conn.msgtype), plan.output[conn.topic], playback_qos(conn)
                )
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, SENSOR_QOS)
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.paused = False
        self._paused_at = 0.0
        self.start_wall = 0.0
        self.last_clock = -1
        self.published = 0
        self._last_spin = 0.0

    def _on_pause(self, request: Any, response: Any) -> Any:
        now = time.monotonic()
        if request.data == self.paused:
            response.success = False
            response.message = "already paused" if self.paused else "not paused, playing"
        elif request.data:
            self.paused, self._paused_at = True, now
            response.success, response.message = True, "paused"
        else:
            shift = now - self._paused_at
            # a pause before playback began delays it only by the part after the start
            self.start_wall += now - max(self._paused_at, self.start_wall)
            self.paused = False
            response.success, response.message = True, f"resumed after {shift:.3f} s"
        log(self).info(response.message)
        return response

    def _wait_until(self, bag_ns: int, executor: Any, stop: StopFlag) -> bool:
        """Sleep until bag time ``bag_ns`` (of this repetition) is due; False on stop."""
        due = (bag_ns - self.plan.first_ns) * 1e-9 / self.args.rate
        while not stop.requested:
            now = time.monotonic()
            if self.paused:
                executor.spin_once(timeout_sec=PAUSED_SPIN)
                self._last_spin = now
                continue
            remaining = self.start_wall + due - now
            if now - self._last_spin > SPIN_PERIOD:
                executor.spin_once(timeout_sec=max(0.0, min(remaining, SPIN_PERIOD)))
                self._last_spin = now
            elif remaining > 0:
                time.sleep(min(remaining, SPIN_PERIOD))
            else:
                return True
        return False

    def _events(self) -> Iterator[tuple[int, Connection | None, bytes]]:
        """One repetition: messages and clock ticks (connection None) in bag-time order."""
        plan = self.plan
        tick = plan.first_ns
        end = plan.first_ns + plan.span_ns
        if plan.connections:
            for conn, t, raw in self.bag.raw(plan.connections, start=plan.first_ns):
                while tick <= t:
                    yield tick, None, b""
                    tick += self.tick_ns
                yield t, conn, raw
        while tick <= end:
            yield tick, None, b""
            tick += self.tick_ns

    def play_once(self, repetition: int, executor: Any, stop: StopFlag) -> bool:
        """Play one repetition; False when stopped."""
        clock_shift = repetition * self.loop_span_ns
        for t, conn, raw in self._events():
            now = t + clock_shift
            if not self._wait_until(now, executor, stop):
                return False
            if now > self.last_clock:  # /clock stays monotonic across repetitions
                self.clock_pub.publish(clock_message(now))
                self.last_clock = now
            if conn is not None:
                self.publishers_by_topic[conn.topic].publish(bytes(raw))
                self.published += 1
        return True

    def wait_before_play(self, executor: Any, stop: StopFlag) -> None:
        """Discovery for ``--discovery-settle`` s, then ``--wait-for-subscribers``
        subscribers per played topic, then until every publisher (``/clock`` too) has
        matched each subscriber found; says so in a line."""
        args = self.args
        settle, wanted = args.discovery_settle, args.wait_for_subscribers
        timeout = args.wait_timeout
        start = time.monotonic()
        while not stop.requested and time.monotonic() - start < settle:
            executor.spin_once(timeout_sec=0.02)
        settled = time.monotonic()
        clock_played = CLOCK_TOPIC in self.bag.topics and (
            args.topics is None or CLOCK_TOPIC in args.topics
        )
        waited = self.played + ([CLOCK_TOPIC] if clock_played else [])
        wait_for_subscribers(self, waited, wanted, timeout, executor, stop)
        counted = time.monotonic()
        publishers = [*self.publishers_by_topic.values(), self.clock_pub]
        counts = wait_for_matches(self, publishers, timeout, executor, stop)
        end = time.monotonic()
        if stop.requested:
            return
        steps = [f"{settled - start:.2f} s of discovery (--discovery-settle {settle:g})"]
        if wanted:
            steps.append(
                f"{counted - settled:.2f} s for {wanted} subscriber(s) per played topic "
                f"(--wait-for-subscribers {wanted})"
            )
        unmatched = {t: c for t, c in counts.items() if c[0] < c[1]}
        if unmatched:
            short = ", ".join(f"{t} {m} of {f}" for t, (m, f) in sorted(unmatched.items()))
            log(self).warning(
                "before play: " + ", ".join(steps) + f", then {end - counted:.2f} s "
                f"(--wait-timeout {timeout:g}) for the matching, which did not finish: matched "
                f"{short}; playing anyway (those subscribers may miss the first messages)"
            )
            return
        log(self).info(
            "before play: " + ", ".join(steps) + f", then {end - counted:.2f} s until every "
            f"subscriber found was matched: {_per_count(counts)}"
        )

    def play(self, executor: Any, stop: StopFlag) -> int:
        plan, args = self.plan, self.args
        if CLOCK_TOPIC in self.bag.topics:
            log(self).info(
                "the bag's recorded /clock is not replayed; /clock comes from the player"
            )
        log(self).info(
            f"playing {args.bag}: {self.played}, {plan.span_ns * 1e-9:g} s from bag time "
            f"{plan.first_ns * 1e-9:.9f} at rate {args.rate:g}" + (", looping" if args.loop else "")
        )
        repetition = 0
        self.start_wall = time.monotonic()
        while self.play_once(repetition, executor, stop) and args.loop:
            repetition += 1
        delivered = _delivered([*self.publishers_by_topic.values(), self.clock_pub], stop)
        if stop.requested:
            log(self).info(f"{stop.signal_name}: stopped after {self.published} messages")
        else:
            log(self).info(
                f"done: {self.published} messages"
                + ("" if delivered else " (some subscribers did not acknowledge all messages)")
            )
        return 0

    def run(self, executor: Any, stop: StopFlag) -> int:
        try:
            self.wait_before_play(executor, stop)
            return self.play(executor, stop)
        finally:
            self.bag.close()


def _plan(bag: Bag, args: argparse.Namespace) -> PlayPlan:
    bag_topics = sorted(bag.topics)
    if args.topics is not None:
        args.topics = [topic_name(t, "--topics", PLAYER_NODE) for t in args.topics]
    selected = args.topics if args.topics is not None else bag_topics
    unknown = [t for t in selected if t not in bag_topics]
    if unknown:
        raise PlayError(f"--topics {' '.join(unknown)}: not in the bag; it has {bag_topics}")
    remaps = _remaps(args.remap, bag_topics)
    conns = [c for c in bag.connections if c.topic in selected and c.topic != CLOCK_TOPIC]
    t0, last = bag.start_ns, bag.end_ns
    offset_s = args.start_offset
    offset_ns = round(offset_s * 1e9)
    if t0 + offset_ns > last and offset_ns > 0:
        raise PlayError(
            f"--start-offset = {offset_s:g}: the bag is {(last - t0) * 1e-9:g} s long; "
            f"valid: 0 <= S <= {(last - t0) * 1e-9:g}"
        )
    return PlayPlan(
        connections=conns,
        output={t: remaps.get(t, t) for t in bag_topics},
        first_ns=t0 + offset_ns,
        span_ns=last - t0 - offset_ns,
    )


# option, what it must be, the test, its type; checked in this order
NUMBERS: tuple[tuple[str, str, Callable[[float], bool], type], ...] = (
    ("rate", "a number > 0 (1 = recorded speed)", lambda v: v > 0, float),
    ("start_offset", "a number >= 0 (s)", lambda v: v >= 0, float),
    ("clock_rate", "a number > 0 (Hz)", lambda v: v > 0, float),
    ("wait_for_subscribers", "an integer >= 0", lambda v: v >= 0, int),
    ("wait_timeout", "a number > 0 (s)", lambda v: v > 0, float),
    ("discovery_settle", "a number >= 0 (s)", lambda v: v >= 0, float),
)


def _build(argv: list[str]) -> BagPlayerNode:
    args = build_parser().parse_args(split_ros_args(argv)[0])
    for name, valid, ok, kind in NUMBERS:
        text = getattr(args, name)
        setattr(args, name, _number(f"--{name.replace('_', '-')}", text, valid, ok, kind))
    # opened and checked as ``analyze`` opens it (the same line and advice for a bag that is
    # missing, not a bag, cut short, its metadata missing or stale, a chunk damaged) before
    # the first message goes out: rosbags would stop mid-play
    bag = Bag(args.bag)
    try:
        return BagPlayerNode(bag, _plan(bag, args), args)
    except BaseException:
        bag.close()
        raise


def _per_count(counts: dict[str, tuple[int, int]]) -> str:
    """Matched subscribers, topics grouped by their count: ``1 on /a, /b; 0 on /clock``."""
    by_count: dict[int, list[str]] = {}
    for topic, (matched, _) in sorted(counts.items()):
        by_count.setdefault(matched, []).append(topic)
    return "; ".join(f"{n} on {', '.join(t)}" for n, t in sorted(by_count.items(), reverse=True))


def _delivered(publishers: list[Any], stop: StopFlag) -> bool:
    """Wait (up to 5 s; 0.3 s after a signal) until the subscribers acknowledged all.

    In short waits, so a signal during the wait still ends the node within a second.
    """
    if stop.requested:
        return all_acked(publishers, 0.3)
    deadline = time.monotonic() + ACK_TIMEOUT
    while time.monotonic() < deadline and not stop.requested:
        if all_acked(publishers, 0.05):
            return True
    return False


INTERFACE = NodeInterface(
    executable="bag_player",
    summary=__doc__,
    options=build_parser,
    publishes=[
        NodeTopic(
            "each played bag topic (--topics, renamed by --remap)",
            "as recorded",
            note="the recorded bytes; transient-local (keep last 1) where the recorded "
            f"publishers were, else {describe_qos(SENSOR_QOS)}",
        ),
        NodeTopic(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", SENSOR_QOS, "the bag time"),
    ],
    services=[
        NodeTopic(
            "~/pause (/bag_player/pause)",
            "std_srvs/srv/SetBool",
            note="true pauses playback and /clock, false resumes",
        )
    ],
)


def main(args: list[str] | None = None) -> None:
    run_node(INTERFACE, _build, args)


if __name__ == "__main__":
    main()
