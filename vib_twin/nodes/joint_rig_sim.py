"""``joint_rig_sim``: the pipe joint on its durability rig (seed 002 §5), live; the clock.

Lockstep (default): at each control period t_k it publishes ``/rig/actuator_state``
stamped t_k and ``/clock``, waits for the ``/rig/actuator_wrench`` command stamped t_k,
integrates to t_k+1 holding the command and publishes ``/rig/joint_states`` and
``/rig/constraint_efforts`` of t_k right after the state of t_k+1 (off the round trip's
critical path). No command within ``command_timeout``, a free-running rig (``-p
lockstep:=false``) leaving ``max_yaw``/``max_ball_x``, a bad command: README, "Lockstep".
"""

from __future__ import annotations

import time
from typing import Any

from geometry_msgs.msg import WrenchStamped

from vib_twin.config import as_float
from vib_twin.errors import VibTwinError
from vib_twin.models.joint_rig import RigOutputs
from vib_twin.nodes.common import StopFlag, TwinNode, all_acked, log, run_node
from vib_twin.nodes.node_help import NodeInterface, NodeTopic, topics_of
from vib_twin.nodes.take import Inbox
from vib_twin.ros_interface import CONFIG_TOPIC, SENSOR_QOS, clock_message, stamp_ns
from vib_twin.systems import SystemName, get_system
from vib_twin.systems.reflexion_joint import (
    ACTUATOR_STATE_TOPIC,
    ACTUATOR_WRENCH_TOPIC,
    CLOCK_TOPIC,
    CONSTRAINT_TOPIC,
    JOINT_TOPIC,
    REFERENCE_TOPIC,
    RIG_SCHEMA,
    ActuatorStateMessage,
    ReflexionJointTwin,
    command_from_message,
    rig_messages,
)

OWN_TOPICS = (CLOCK_TOPIC, ACTUATOR_STATE_TOPIC, JOINT_TOPIC, CONSTRAINT_TOPIC, CONFIG_TOPIC)
START_SETTLE = 0.2  # s after discovery before the first step: endpoints finish matching
SERVICE_EVERY = 1000  # steps between executor turns (the loop reads commands directly)
INTERFACE = NodeInterface(
    executable="joint_rig_sim",
    summary=__doc__,
    schema=RIG_SCHEMA,
    publishes=topics_of(get_system(SystemName.REFLEXION_JOINT).topics(), OWN_TOPICS),
    subscribes=[
        NodeTopic(
            ACTUATOR_WRENCH_TOPIC,
            "geometry_msgs/msg/WrenchStamped",
            SENSOR_QOS,
            "the command of yaw_controller, stamped like the state it answers",
        )
    ],
)


class JointRigNode(TwinNode):
    def __init__(self) -> None:
        super().__init__("joint_rig_sim", RIG_SCHEMA)
        self.twin = ReflexionJointTwin(self.values)
        if self.twin.scenario.kind != "yaw_test":
            raise VibTwinError(
                f"scenario = {self.twin.scenario.name!r} is a {self.twin.scenario.kind} run of "
                "the unconstrained joint; the rig runs kind yaw_test scenarios (run the others "
                "with `vib-twin simulate reflexion_joint`)"
            )
        self.rig = self.twin.rig()  # its compiled kernels load here, at start-up
        topics = get_system(SystemName.REFLEXION_JOINT).topics()
        self.advertise(topics, self.twin.config_text(), OWN_TOPICS)
        self.state_publisher = self.publishers_by_topic[ACTUATOR_STATE_TOPIC]
        self.clock_publisher = self.publishers_by_topic[CLOCK_TOPIC]
        self.state_message = ActuatorStateMessage()
        self.command_timeout = as_float(self.values, "command_timeout")
        self.command: tuple[int, float, float] | None = None  # (stamp ns, F_X, F_Z)
        self.rejected = 0
        self.commands = Inbox(
            self,
            [
                self.create_subscription(
                    WrenchStamped, ACTUATOR_WRENCH_TOPIC, self.on_command, SENSOR_QOS
                )
            ],
        )

    def on_command(self, msg: Any) -> None:
        try:
            ns = stamp_ns(msg.header.stamp)
            fx, fz = command_from_message(msg)
        except ValueError as exc:
            self.rejected += 1
            log(self).warning(
                f"{ACTUATOR_WRENCH_TOPIC}: command ignored: {exc}", throttle_duration_sec=1.0
            )
            return
        self.command = (ns, fx, fz)

    def publish_state(self, k: int) -> None:
        """The measured state at t_k first (the controller starts on it), then ``/clock``.

        ``/clock`` and the outputs are built and sent only while someone subscribes (a
        count is ~1 us; a volatile write that no reader has matched reaches nobody anyway):
        ~10 us a step off the rig's CPU, which the round trip shares on a small machine."""
        ns = self.twin.stamp_ns(k)
        self.state_publisher.publish(self.state_message.fill(ns, self.rig.actuator_state()))
        if self.clock_publisher.get_subscription_count():
            self.clock_publisher.publish(clock_message(ns))

    def outputs_due(self, k: int, fx: float, fz: float) -> tuple[int, RigOutputs] | None:
        """What the rig reports at t_k under the command, at ``joint_state_rate``."""
        if k % self.twin.joint_decimation:
            return None
        return k, self.rig.outputs(fx, fz)

    def publish_outputs(self, due: tuple[int, RigOutputs] | None) -> None:
        if due is None:
            return
        outputs = self.twin.measured_outputs(due[1])
        for topic, msg in rig_messages(self.twin.stamp_ns(due[0]), outputs):
            publisher = self.publishers_by_topic[topic]
            if publisher.get_subscription_count():
                publisher.publish(msg)

    def run(self, executor: Any, stop: StopFlag) -> int:
        failed = False
        try:
            _wait_for_graph(self, executor, stop)
            if stop.requested:
                return 0
            mode = "lockstep" if self.values["lockstep"] else "free-running"
            log(self).info(
                f"scenario {self.twin.scenario.name}: {self.twin.steps} steps of "
                f"{self.twin.control_ns} ns, {mode}"
            )
            started = time.monotonic()
            if self.values["lockstep"]:
                _lockstep(self, executor, stop)
            else:
                _free_running(self, executor, stop)
            wall = time.monotonic() - started
            log(self).info(
                f"{stop.signal_name}: stopped at step {self.rig.step_index}/{self.twin.steps}"
                if stop.requested
                else f"yaw test done: {self.twin.steps} steps in {wall:.2f} s "
                f"({self.twin.steps / max(wall, 1e-9):.0f} steps/s), {self.rejected} bad commands"
            )
            return 0
        except VibTwinError:
            failed = True
            raise
        finally:
            all_acked(self.data_publishers(), 0.3 if stop.requested or failed else 3.0)


def _wait_for_graph(node: JointRigNode, executor: Any, stop: StopFlag) -> None:
    """The controller (a publisher of commands, a subscriber of the state) and, with
    ``wait_for_subscribers`` = n, n recorders on every data topic of the run."""
    n = int(as_float(node.values, "wait_for_subscribers"))
    timeout = as_float(node.values, "wait_timeout")
    wanted = {
        ACTUATOR_STATE_TOPIC: 1 + n,  # controller + recorders
        JOINT_TOPIC: n,
        CONSTRAINT_TOPIC: n,
        ACTUATOR_WRENCH_TOPIC: 1 + n,  # this node + recorders
        REFERENCE_TOPIC: n,
    }
    deadline = time.monotonic() + timeout
    said = False
    while not stop.requested:
        counts = {t: node.count_subscribers(t) for t in wanted}
        controller = node.count_publishers(ACTUATOR_WRENCH_TOPIC)
        if controller >= 1 and all(counts[t] >= c for t, c in wanted.items()):
            break
        if not said:  # once: the wait may last wait_timeout with nothing else to read
            log(node).info(
                f"waiting up to wait_timeout = {timeout:g} s for yaw_controller (a publisher of "
                f"{ACTUATOR_WRENCH_TOPIC} that subscribes to {ACTUATOR_STATE_TOPIC})"
                + (
                    f" and for {n} recorder(s) (wait_for_subscribers = {n}) subscribed "
                    f"to {', '.join(wanted)}"
                    if n
                    else ""
                )
            )
            said = True
        if time.monotonic() > deadline:
            short = sorted(t for t, c in wanted.items() if counts[t] < c)
            raise VibTwinError(
                f"after wait_timeout = {timeout:g} s: {controller} publisher(s) of "
                f"{ACTUATOR_WRENCH_TOPIC} (is yaw_controller running?); topics short of "
                f"subscribers (wait_for_subscribers = {n}): {short}"
            )
        executor.spin_once(timeout_sec=0.02)
    settle = time.monotonic() + START_SETTLE
    while not stop.requested and time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.02)


def _wait_for_command(node: JointRigNode, k: int, executor: Any, stop: StopFlag) -> bool:
    """Spin until the command stamped t_k arrives; False on a stop request."""
    ns = node.twin.stamp_ns(k)
    timeout = node.command_timeout
    deadline = time.monotonic() + timeout
    if k % SERVICE_EVERY == 0:
        executor.spin_once(timeout_sec=0.0)  # parameter services, graph events
    while node.command is None or node.command[0] != ns:
        msg = node.commands.take()
        if msg is not None:
            node.on_command(msg)
            continue
        if stop.requested:
            return False
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise VibTwinError(
                f"no command on {ACTUATOR_WRENCH_TOPIC} for step {k} (t = {ns * 1e-9:.4f} s) "
                f"within command_timeout = {timeout:g} s: the controller stopped or is too "
                f"slow; stopping the test ({node.rejected} bad commands ignored)"
            )
        node.commands.wait(min(remaining, 0.1))
    return True


def _lockstep(node: JointRigNode, executor: Any, stop: StopFlag) -> None:
    steps = node.twin.steps
    max_yaw, max_x = as_float(node.values, "max_yaw"), as_float(node.values, "max_ball_x")
    due: tuple[int, RigOutputs] | None = None  # the outputs of t_k-1, sent after state t_k
    for k in range(steps + 1):
        node.publish_state(k)
        node.publish_outputs(due)  # before waiting: a stopped run has sent all it computed
        due = None
        if not _wait_for_command(node, k, executor, stop):
            return
        assert node.command is not None
        _, fx, fz = node.command
        due = node.outputs_due(k, fx, fz)
        if k < steps:
            node.rig.advance(fx, fz)
            # a finite but absurd command (1e300 N) or a controller that destabilises the
            # rig: stop before a state that is no test is published
            why = node.rig.diverged(max_yaw, max_x)
            if why:
                node.publish_outputs(due)
                raise VibTwinError(
                    f"rig diverged at step {k + 1} (t = {node.twin.stamp_ns(k + 1) * 1e-9:.4f} s)"
                    f" under the command F_X = {fx:.6g} N, F_Z = {fz:.6g} N: {why}; the last "
                    "state within bounds was published, the test is stopped"
                )
    node.publish_outputs(due)


def _free_running(node: JointRigNode, executor: Any, stop: StopFlag) -> None:
    """Wall-clock pace, the latest command held; late steps catch up in a burst."""
    node.publish_state(0)
    if not _wait_for_command(node, 0, executor, stop):
        return
    period = node.twin.control_ns * 1e-9 / as_float(node.values, "real_time_factor")
    max_yaw, max_x = as_float(node.values, "max_yaw"), as_float(node.values, "max_ball_x")
    start = time.monotonic()
    k = 0
    while not stop.requested and k < node.twin.steps:
        due = min(int((time.monotonic() - start) / period), node.twin.steps)
        while k < due:
            assert node.command is not None
            _, fx, fz = node.command
            node.publish_outputs(node.outputs_due(k, fx, fz))
            node.rig.advance(fx, fz)
            k += 1
            while (msg := node.commands.take()) is not None:
                node.on_command(msg)
            why = node.rig.diverged(max_yaw, max_x)
            if why:
                raise VibTwinError(
                    f"free-running rig diverged at step {k} (t = {node.twin.stamp_ns(k) * 1e-9:.4f}"
                    f" s): {why}; the last finite state was published, the test is stopped "
                    "(use lockstep:=true: a sampled PD with delay needs ~20 kHz at these gains)"
                )
            node.publish_state(k)
        executor.spin_once(timeout_sec=max(0.0, start + (k + 1) * period - time.monotonic()))


def main(args: list[str] | None = None) -> None:
    run_node(INTERFACE, lambda _: JointRigNode(), args)


if __name__ == "__main__":
    main()
