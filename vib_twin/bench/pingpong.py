"""Bare rclpy ping-pong, the baseline of the rig/controller lockstep.

    python -m vib_twin.bench.pingpong pong              # answers every state with a wrench
    python -m vib_twin.bench.pingpong ping ROUND_TRIPS  # prints "pingpong: N round trips in
                                                        #   T s (R/s)"

The same messages as the lockstep (``sensor_msgs/JointState`` of the actuator state one
way, ``geometry_msgs/WrenchStamped`` stamped alike back), built the same way (one message
object each side, refilled per round trip: ``ActuatorStateMessage``, ``WrenchMessage``), the
same QoS (SENSOR_QOS) and the same way of reading (a wait set on the one subscription, as
``vib_twin.nodes.take.Inbox``), with no model and no controller: what the middleware alone allows
per round trip.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from vib_twin.nodes.common import StopFlag, make_executor, run_main
from vib_twin.nodes.take import Inbox
from vib_twin.ros_interface import SENSOR_QOS, stamp_ns
from vib_twin.systems.reflexion_joint import ActuatorStateMessage, WrenchMessage

STATE_TOPIC = "/bench/actuator_state"
WRENCH_TOPIC = "/bench/actuator_wrench"
STEP_NS = 100_000  # 10 kHz stamps, as the rig
MATCH_TIMEOUT = 20.0  # s for the other side to appear
IDLE_TIMEOUT = 2.0  # s without a state after the first: the pinger is done
SETTLE = 0.2  # s after discovery (the rig waits the same START_SETTLE)


def _ping(stop: StopFlag, round_trips: int) -> int:
    node = Node("bench_ping")
    executor = make_executor(node)
    publisher = node.create_publisher(JointState, STATE_TOPIC, SENSOR_QOS)
    replies = Inbox(
        node, [node.create_subscription(WrenchStamped, WRENCH_TOPIC, lambda _: None, SENSOR_QOS)]
    )
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT
        while node.count_subscribers(STATE_TOPIC) < 1 or node.count_publishers(WRENCH_TOPIC) < 1:
            if stop.requested:
                return 1
            if time.monotonic() > deadline:
                print(f"pingpong: no pong within {MATCH_TIMEOUT:g} s", file=sys.stderr)
                return 2
            executor.spin_once(timeout_sec=0.02)
        settle = time.monotonic() + SETTLE
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.02)
        measured = (0.0, 0.0, 0.0, 0.0)
        state = ActuatorStateMessage()
        start = time.perf_counter()
        for k in range(round_trips):
            ns = k * STEP_NS
            publisher.publish(state.fill(ns, measured))
            reply_deadline = time.monotonic() + 5.0
            while True:
                msg = replies.take()
                if msg is not None and stamp_ns(msg.header.stamp) == ns:
                    break
                if msg is None:
                    if stop.requested or time.monotonic() > reply_deadline:
                        print(f"pingpong: no reply to round trip {k}", file=sys.stderr)
                        return 2
                    replies.wait(0.1)
        wall = time.perf_counter() - start
        print(
            f"pingpong: {round_trips} round trips in {wall:.3f} s "
            f"({round_trips / max(wall, 1e-9):.0f} round trips/s)",
            flush=True,
        )
        return 0
    finally:
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()


def _pong(stop: StopFlag) -> int:
    node = Node("bench_pong")
    executor = make_executor(node)
    publisher = node.create_publisher(WrenchStamped, WRENCH_TOPIC, SENSOR_QOS)
    answered = 0
    last = time.monotonic()
    wrench = WrenchMessage()

    def answer(msg: Any) -> None:
        nonlocal answered, last
        publisher.publish(wrench.fill(stamp_ns(msg.header.stamp), 0.0, 0.0))
        answered += 1
        last = time.monotonic()

    # an executor turn (for the graph) may take a state too: its callback answers it
    states = Inbox(node, [node.create_subscription(JointState, STATE_TOPIC, answer, SENSOR_QOS)])
    last_spin = 0.0
    try:
        while not stop.requested:
            msg: Any = states.take()
            if msg is not None:
                answer(msg)
                continue
            if answered and time.monotonic() - last > IDLE_TIMEOUT:
                break
            if time.monotonic() - last_spin > 0.1:
                executor.spin_once(timeout_sec=0.0)
                last_spin = time.monotonic()
            states.wait(0.1)
        return 0
    finally:
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()


def _body(argv: list[str]) -> Any:
    if len(argv) == 2 and argv[0] == "ping" and argv[1].isdigit():
        n = int(argv[1])
        return lambda stop: _ping(stop, n)
    if argv == ["pong"]:
        return _pong
    return None


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    body = _body(args)
    if body is None:
        print("usage: python -m vib_twin.bench.pingpong ping ROUND_TRIPS | pong", file=sys.stderr)
        sys.exit(2)
    sys.exit(run_main(body, []))


if __name__ == "__main__":
    main()
