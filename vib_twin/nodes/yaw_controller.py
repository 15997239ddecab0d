"""``yaw_controller``: the rig's PD yaw-test controller (seed 002 eqs. 2-5 and 7), live.

Answers every ``/rig/actuator_state`` with the ``/rig/actuator_wrench`` command stamped
like the state (the rig in lockstep waits for exactly that stamp) and publishes the desired
motion on ``/yaw_test/reference`` at ``reference_rate``, after the command (off the
lockstep's critical path; one reused command message, refilled: ~0.5 us instead of ~7).
A malformed, non-finite or out-of-order state is ignored with a throttled warning: no
command is computed from it.
Exits by itself ``idle_timeout`` s after the last state (the rig finished or died).
"""

from __future__ import annotations

import math
import time
from typing import Any

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from vib_twin.config import as_float
from vib_twin.nodes.common import LiveNode, StopFlag, all_acked, log, run_node, serve
from vib_twin.nodes.node_help import NodeInterface, NodeTopic
from vib_twin.nodes.take import Inbox
from vib_twin.ros_interface import SENSOR_QOS, stamp_ns
from vib_twin.systems.reflexion_joint import (
    ACTUATOR_STATE_TOPIC,
    ACTUATOR_WRENCH_TOPIC,
    CONTROLLER_SCHEMA,
    REFERENCE_TOPIC,
    WrenchMessage,
    controller_from,
    measured_from_message,
    reference_message,
)

INTERFACE = NodeInterface(
    executable="yaw_controller",
    summary=__doc__,
    schema=CONTROLLER_SCHEMA,
    publishes=[
        NodeTopic(
            ACTUATOR_WRENCH_TOPIC,
            "geometry_msgs/msg/WrenchStamped",
            SENSOR_QOS,
            "the PD command F_X, F_Z, stamped like the state it answers",
        ),
        NodeTopic(
            REFERENCE_TOPIC,
            "sensor_msgs/msg/JointState",
            SENSOR_QOS,
            "the desired motion, at reference_rate",
        ),
    ],
    subscribes=[
        NodeTopic(
            ACTUATOR_STATE_TOPIC,
            "sensor_msgs/msg/JointState",
            SENSOR_QOS,
            "the measured actuator state from joint_rig_sim",
        )
    ],
)


class YawControllerNode(LiveNode):
    def __init__(self) -> None:
        super().__init__("yaw_controller", CONTROLLER_SCHEMA)
        self.controller = controller_from(self.values)
        self.reference_ns = round(1e9 / as_float(self.values, "reference_rate"))
        self.last_reference = -1
        self.last_stamp = -1
        self.last_state_wall = 0.0
        self.answered = 0
        self.rejected = 0
        self.wrench_message = WrenchMessage()
        self.wrench_publisher = self.create_publisher(
            WrenchStamped, ACTUATOR_WRENCH_TOPIC, SENSOR_QOS
        )
        self.reference_publisher = self.create_publisher(JointState, REFERENCE_TOPIC, SENSOR_QOS)
        self.states = Inbox(
            self,
            [self.create_subscription(JointState, ACTUATOR_STATE_TOPIC, self.on_state, SENSOR_QOS)],
        )

    def on_state(self, msg: Any) -> None:
        try:
            ns = stamp_ns(msg.header.stamp)
            measured = measured_from_message(msg)
            if ns <= self.last_stamp:
                raise ValueError(f"stamp {ns} ns is not after the last one ({self.last_stamp} ns)")
            fx, fz = self.controller.command(ns * 1e-9, measured)
            if not (math.isfinite(fx) and math.isfinite(fz)):
                # finite but absurd states (1e301 m) overflow the PD law: never send that
                raise ValueError(f"the command for {measured!r} overflows (F = {fx!r}, {fz!r} N)")
        except ValueError as exc:
            self.rejected += 1
            log(self).warning(
                f"{ACTUATOR_STATE_TOPIC}: state ignored: {exc}", throttle_duration_sec=1.0
            )
            return
        self.last_stamp = ns
        self.last_state_wall = time.monotonic()
        self.wrench_publisher.publish(self.wrench_message.fill(ns, fx, fz))
        self.answered += 1
        if ns // self.reference_ns != self.last_reference:
            self.last_reference = ns // self.reference_ns
            if self.reference_publisher.get_subscription_count():  # as the rig's outputs
                self.reference_publisher.publish(reference_message(ns, self.controller))

    def rig_stopped(self, now: float) -> bool:
        idle = as_float(self.values, "idle_timeout")
        if not (self.answered and now - self.last_state_wall > idle):
            return False
        log(self).info(
            f"no state for idle_timeout = {idle:g} s after {self.answered} commands:"
            " the rig has stopped; exiting"
        )
        return True

    def run(self, executor: Any, stop: StopFlag) -> int:
        try:
            serve(self.states, lambda _, msg: self.on_state(msg), executor, stop, self.rig_stopped)
            return 0
        finally:
            publishers = [self.wrench_publisher, self.reference_publisher]
            all_acked(publishers, 0.3 if stop.requested else 2.0)


def main(args: list[str] | None = None) -> None:
    run_node(INTERFACE, lambda _: YawControllerNode(), args)


if __name__ == "__main__":
    main()
