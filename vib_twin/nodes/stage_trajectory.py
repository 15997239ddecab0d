"""``stage_trajectory``: publishes the XY-stage move of a scenario.

* ``/xy_stage/trajectory`` (transient-local): the planned move (README, "Topics
  (isolation_table)"); a late joiner still gets it.
* ``/xy_stage/joint_states`` (sensor_msgs/JointState): the setpoint at every sample time
  k / rate_hz of simulation time, following ``/clock``. Samples the node missed (it joined
  late, or several ticks came at once) are filled in, so the stream has no gaps, up to
  ``MAX_CLOCK_JUMP_S`` (60 s): a /clock further ahead is ignored with a warning unless the
  next one continues from it (a stage joining a long run late), and then the stream goes on
  from there without filling the gap. A /clock that goes back or repeats publishes nothing.

Runs until SIGINT/SIGTERM, taking ``/clock`` straight from its subscription (``serve``: an
executor turn per 1 kHz tick would cost a third of the period).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from vib_twin.config import as_float
from vib_twin.nodes.common import LiveNode, StopFlag, all_acked, log, run_node, serve
from vib_twin.nodes.node_help import NodeInterface, NodeTopic
from vib_twin.nodes.take import Inbox
from vib_twin.ros_interface import LATCHED_QOS, SENSOR_QOS, stamp_ns
from vib_twin.systems.isolation_table import (
    STAGE_JOINT_TOPIC,
    STAGE_SCHEMA,
    TRAJECTORY_TOPIC,
    scenario_from,
    stage_setpoints,
    trajectory_from_message,
    trajectory_message,
)

# A /clock this far (s of simulation time) past the last one is taken only when the next
# /clock continues from it: one stray stamp must not make the node fill (and publish) years
# of setpoints, while a stage that joined late or stalled still follows the clock.
MAX_CLOCK_JUMP_S = 60.0
FILL_CHUNK = 10_000  # setpoints evaluated at once when filling a gap (bounded memory)
INTERFACE = NodeInterface(
    executable="stage_trajectory",
    summary=__doc__,
    schema=STAGE_SCHEMA,
    publishes=[
        NodeTopic(
            TRAJECTORY_TOPIC,
            "trajectory_msgs/msg/JointTrajectory",
            LATCHED_QOS,
            "the planned move of the scenario, once",
        ),
        NodeTopic(
            STAGE_JOINT_TOPIC,
            "sensor_msgs/msg/JointState",
            SENSOR_QOS,
            "the setpoint at every sample time, following /clock",
        ),
    ],
    subscribes=[
        NodeTopic("/clock", "rosgraph_msgs/msg/Clock", SENSOR_QOS, "from isolation_table_sim")
    ],
)


class StageTrajectoryNode(LiveNode):
    def __init__(self) -> None:
        super().__init__("stage_trajectory", STAGE_SCHEMA)
        scenario = scenario_from(self.values)
        self.message = trajectory_message(scenario.trajectory())
        self.trajectory = trajectory_from_message(self.message)  # exactly what others see
        self.dt_ns = 1e9 / as_float(self.values, "rate_hz")
        self.next_sample = 0
        self.far_clock: int | None = None  # sample of an unconfirmed far jump
        self.rejected = 0
        self.trajectory_publisher = self.create_publisher(
            JointTrajectory, TRAJECTORY_TOPIC, LATCHED_QOS
        )
        self.setpoint_publisher = self.create_publisher(JointState, STAGE_JOINT_TOPIC, SENSOR_QOS)
        self.clock = Inbox(
            self, [self.create_subscription(Clock, "/clock", self.on_clock, SENSOR_QOS)]
        )
        self.trajectory_publisher.publish(self.message)
        log(self).info(
            f"scenario {scenario.name}: {len(self.message.points)} points, move ends at "
            f"{self.trajectory.end_time:g} s"
        )

    def on_clock(self, msg: Any) -> None:
        try:
            now = stamp_ns(msg.clock)
        except ValueError as exc:
            self.rejected += 1
            log(self).warning(f"/clock ignored: {exc}", throttle_duration_sec=1.0)
            return
        last = int(np.floor(now / self.dt_ns + 1e-6))
        if last < self.next_sample:
            return  # time went backwards or repeated: nothing new to publish
        first = self.next_sample
        max_jump = round(MAX_CLOCK_JUMP_S * 1e9 / self.dt_ns)
        jump = last - first
        if jump > max_jump:
            far = self.far_clock
            if far is None or not far < last <= far + max_jump:
                self.far_clock = last
                self.rejected += 1
                log(self).warning(
                    f"/clock ignored: {now} ns is {jump * self.dt_ns * 1e-9:.6g} s past the "
                    "last setpoint; taken when the next /clock continues from it",
                    throttle_duration_sec=1.0,
                )
                return
            first = far  # continue from the jump; the samples before it are not filled
            log(self).warning(
                f"/clock jumped {(far - self.next_sample) * self.dt_ns * 1e-9:.6g} s ahead; "
                f"setpoints from t = {far * self.dt_ns * 1e-9:.6g} s on",
                throttle_duration_sec=1.0,
            )
        self.far_clock = None
        for start in range(first, last + 1, FILL_CHUNK):
            ks = np.arange(start, min(start + FILL_CHUNK, last + 1))
            setpoints = stage_setpoints(np.round(ks * self.dt_ns).astype(np.int64), self.trajectory)
            for i in range(len(setpoints)):
                self.setpoint_publisher.publish(setpoints.message(i))
        self.next_sample = last + 1

    def run(self, executor: Any, stop: StopFlag) -> int:
        serve(self.clock, lambda _, msg: self.on_clock(msg), executor, stop)
        all_acked([self.setpoint_publisher], 1.0)
        return 0


def main(args: list[str] | None = None) -> None:
    run_node(INTERFACE, lambda _: StageTrajectoryNode(), args)


if __name__ == "__main__":
    main()
