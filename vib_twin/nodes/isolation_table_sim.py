"""``isolation_table_sim``: the isolation-table twin live on ROS 2 topics.

Takes the stage motion from ``/xy_stage/trajectory`` (transient-local) and evaluates it at
its own integration times, so the result does not depend on message timing; publishes
``/table/imu``, ``/table/joint_states`` and ``/clock`` (it is the clock), plus the run
description on ``/vib_twin/config``; exits when the move plus the settling time is done.
Paced like ``cab_seat_sim``: at a real-time factor > 0 on a deadline schedule
(``run_on_deadlines``, SCHED_FIFO when allowed) with a ``publish timing`` line at the end.
"""

from __future__ import annotations

import time
from typing import Any

from trajectory_msgs.msg import JointTrajectory

from vib_twin.config import as_float
from vib_twin.errors import VibTwinError
from vib_twin.nodes.common import StopFlag, TwinNode, log, prefer_asynchronous_publication, run_node
from vib_twin.nodes.node_help import NodeInterface, NodeTopic, topics_of
from vib_twin.ros_interface import CONFIG_TOPIC, LATCHED_QOS
from vib_twin.systems import SystemName, get_system
from vib_twin.systems.isolation_table import (
    STAGE_JOINT_TOPIC,
    TRAJECTORY_TOPIC,
    IsolationTableTwin,
    trajectory_from_message,
)

OWN_TOPICS = ("/clock", "/table/imu", "/table/joint_states", CONFIG_TOPIC)
# Longest run a trajectory may ask for: 2.8 h at 1 kHz. The simulation holds a time array
# of its steps, so a stray time_from_start of 68 years (2^31 s) must be refused here, not
# fail (or exhaust memory) when the run starts.
MAX_RUN_SAMPLES = 10_000_000
INTERFACE = NodeInterface(
    executable="isolation_table_sim",
    summary=__doc__,
    schema=get_system(SystemName.ISOLATION_TABLE).schema,
    publishes=topics_of(get_system(SystemName.ISOLATION_TABLE).topics(), OWN_TOPICS),
    subscribes=[
        NodeTopic(
            TRAJECTORY_TOPIC,
            "trajectory_msgs/msg/JointTrajectory",
            LATCHED_QOS,
            "the stage move from stage_trajectory; the run starts when it arrives",
        )
    ],
)


class IsolationTableSimNode(TwinNode):
    def __init__(self) -> None:
        system = get_system(SystemName.ISOLATION_TABLE)
        super().__init__("isolation_table_sim", system.schema)
        self.twin = IsolationTableTwin(self.values)  # scenario: which masses ride the stage
        self.advertise(system.topics(), self.twin.config_text(), OWN_TOPICS)
        self.trajectory_msg: Any = None
        self.rejected = ""
        self.rejected_count = 0
        self.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, self.on_trajectory, LATCHED_QOS)
        self.sim: Any = None

    def on_trajectory(self, msg: Any) -> None:
        if self.sim is not None:
            log(self).warning(
                f"{TRAJECTORY_TOPIC}: a new trajectory during a run is ignored",
                throttle_duration_sec=1.0,
            )
            return
        try:
            self.check_runnable(msg)
        except (VibTwinError, ValueError) as exc:
            self.rejected = str(exc)
            self.rejected_count += 1
            log(self).warning(f"ignored a bad trajectory: {exc}", throttle_duration_sec=1.0)
            return
        self.trajectory_msg = msg

    def check_runnable(self, msg: Any) -> None:
        """What ``start`` will do with the message, without running it: a trajectory that
        passes cannot stop the run later (joints the stage masses need, a run length)."""
        trajectory = trajectory_from_message(msg)
        try:
            self.twin.model(trajectory)  # every moving mass rides a joint of the trajectory
        except VibTwinError as exc:
            raise VibTwinError(f"{TRAJECTORY_TOPIC}: {exc}") from None
        duration = self.twin.duration(trajectory)
        samples = round(duration / self.twin.dt)
        if not 1 <= samples <= MAX_RUN_SAMPLES:
            raise VibTwinError(
                f"{TRAJECTORY_TOPIC}: the run would last {duration:.6g} s ({samples} samples at "
                f"rate_hz = {1 / self.twin.dt:g}); valid: 1 to {MAX_RUN_SAMPLES} samples (the "
                "move ends after t = 0 and within a few hours)"
            )

    def start(self) -> None:
        trajectory = trajectory_from_message(self.trajectory_msg)
        self.sim = self.twin.simulation(trajectory)
        self.sample_count = self.sim.steps + 1
        log(self).info(
            f"scenario {self.twin.scenario.name}: move ends at {trajectory.end_time:g} s, "
            f"{self.sample_count} samples at {as_float(self.values, 'rate_hz'):g} Hz"
        )

    def prepare(self, k: int) -> list[tuple[Any, Any]]:
        if k > 0:
            self.sim.advance()
        x, v, a = self.sim.outputs()
        return [
            (self.publishers_by_topic[topic], msg)
            for topic, msg in self.twin.live_messages(k, x, v, a)
        ]

    def done_text(self, delivered: bool) -> str:
        return (
            f"scenario done: {self.sample_count} samples ({STAGE_JOINT_TOPIC} comes from "
            "stage_trajectory)"
        )

    def run(self, executor: Any, stop: StopFlag) -> int:
        _wait_for_trajectory(self, executor, stop)
        if stop.requested:
            return 0
        self.start()
        self.wait_for_recorders(executor, stop, STAGE_JOINT_TOPIC)  # it starts with our /clock
        return self.run_samples(executor, stop, self.sim.dt)


def _wait_for_trajectory(node: IsolationTableSimNode, executor: Any, stop: StopFlag) -> None:
    timeout = as_float(node.values, "wait_timeout")
    deadline = time.monotonic() + timeout
    while node.trajectory_msg is None and not stop.requested:
        if time.monotonic() > deadline:
            why = f"; the last one was refused: {node.rejected}" if node.rejected else ""
            raise VibTwinError(
                f"no stage trajectory on {TRAJECTORY_TOPIC} within wait_timeout = "
                f"{timeout:g} s (is stage_trajectory running?){why}"
            )
        executor.spin_once(timeout_sec=0.05)


def main(args: list[str] | None = None) -> None:
    prefer_asynchronous_publication()
    run_node(INTERFACE, lambda _: IsolationTableSimNode(), args)


if __name__ == "__main__":
    main()
