"""``cab_seat_sim``: the cab-seat twin live on ROS 2 topics, paced by a real-time factor.

Publishes /seat/imu, /cab/imu, /cab/joint_states, /cab/mounts and /clock stamped with
simulation time (sample k at k / rate_hz), plus the run description on /vib_twin/config,
and exits when the scenario ends. At a real-time factor > 0, sample k goes out at its
deadline k / (rate_hz x real_time_factor) after the start (``run_on_deadlines``: the model
is stepped and the messages built ahead, the node's threads on SCHED_FIFO when the system
allows it, ``VIB_TWIN_REALTIME_PRIORITY``=0 turns that off), and a ``publish timing`` line
at the end tells how late the samples went out; 0 publishes as fast as possible.

With ``-p base_excitation:=mount_imu`` the base motion comes from the mount accelerometers
on ``mount_imu_topics`` instead (:class:`MountImuNode`; README, "Field data into the twin").
"""

from __future__ import annotations

import heapq
import time
from functools import partial
from typing import Any

import numpy as np
from sensor_msgs.msg import Imu

from vib_twin.config import as_float
from vib_twin.errors import ConfigError
from vib_twin.nodes.common import (
    LiveNode,
    StopFlag,
    TwinNode,
    all_acked,
    log,
    prefer_asynchronous_publication,
    run_node,
    serve,
)
from vib_twin.nodes.node_help import NodeInterface, NodeTopic, topics_of
from vib_twin.nodes.ros_args import ros_parameter
from vib_twin.nodes.take import Inbox
from vib_twin.resources import check_fits
from vib_twin.ros_interface import INPUT_QOS, checked_acceleration, stamp_ns
from vib_twin.systems import SystemName, get_system
from vib_twin.systems.cab_seat import CabSeatTwin, MountStream, held_run

INTERFACE = NodeInterface(
    executable="cab_seat_sim",
    summary=__doc__,
    schema=get_system(SystemName.CAB_SEAT).schema,
    publishes=topics_of(get_system(SystemName.CAB_SEAT).topics()),
    subscribes=[
        NodeTopic(
            "each topic of mount_imu_topics",
            "sensor_msgs/msg/Imu",
            INPUT_QOS,
            "with -p base_excitation:=mount_imu only: the mount accelerometers, in mount order",
        )
    ],
)


class _CabSeatNode(TwinNode):
    """What both modes share: parameters, the twin, its publishers, the run description."""

    def __init__(self) -> None:
        system = get_system(SystemName.CAB_SEAT)
        super().__init__("cab_seat_sim", system.schema)
        self.twin = CabSeatTwin(self.values)
        self.advertise(system.topics(), self.twin.config_text())


class MountImuNode(_CabSeatNode):
    """The twin fed by mount accelerometers: mount samples in, the twin's topics out."""

    def __init__(self) -> None:
        super().__init__()
        self.stream = MountStream(self.twin)
        topics = self.values["mount_imu_topics"]
        assert isinstance(topics, list)
        if len(topics) != self.stream.n:
            raise ConfigError(
                f"mount_imu_topics has {len(topics)} topics; the model has {self.stream.n} "
                "mounts (one accelerometer topic per mount, in mount order)"
            )
        self.input_topics = [str(t) for t in topics]
        # stamp -> (wall time first seen, mount -> specific force z); the stamps as a heap
        # (each topic is in order, topics interleave: an older stamp may come late)
        self.pending: dict[int, tuple[float, dict[int, float]]] = {}
        self.order: list[int] = []
        self.last_input_wall = 0.0
        self.samples = 0
        self.rejected = 0  # mount messages ignored (malformed, off the grid, too late)
        self.inputs: Inbox | None = None

    def listen(self) -> None:
        """Subscribe to the mounts (after the outputs' subscribers are there: a player
        waiting for our subscriptions then knows the whole chain is ready). The samples
        are taken from the subscription handles: at 4 x 1 kHz an executor turn per
        message would fall behind."""
        subs = [
            self.create_subscription(Imu, topic, partial(self.on_mount, i, topic), INPUT_QOS)
            for i, topic in enumerate(self.input_topics)
        ]
        self.inputs = Inbox(self, subs)
        log(self).info(f"base excitation from {', '.join(self.input_topics)}")

    def on_mount(self, mount: int, topic: str, msg: Any) -> None:
        try:
            ns = stamp_ns(msg.header.stamp)
            (value,) = checked_acceleration((float(msg.linear_acceleration.z),))
            # refused now, not after waiting in ``pending``: off the grid or already
            # stepped past (a gap is judged when the set is stepped: inputs queue ahead)
            self.stream.sample_index(ns, bridge=False)
        except ValueError as exc:
            self.rejected += 1
            log(self).warning(f"{topic}: sample ignored: {exc}", throttle_duration_sec=1.0)
            return
        if ns not in self.pending:
            self.pending[ns] = (time.monotonic(), {})
            heapq.heappush(self.order, ns)
        self.pending[ns][1].setdefault(mount, value)
        self.last_input_wall = time.monotonic()

    def process(self, now: float) -> None:
        """Step every complete mount set in stamp order. The oldest set waits for its last
        mount; one that stays incomplete for ``idle_timeout`` is a lost sample, dropped
        (bridged by the next one)."""
        patience = as_float(self.values, "idle_timeout")
        while self.order:
            stamp = self.order[0]
            first_seen, row = self.pending[stamp]
            if len(row) < self.stream.n:
                # dropped even while no set has completed: a dead mount sensor must not make
                # ``pending`` grow for the whole run
                if now - first_seen < patience:
                    return
                missing = [i + 1 for i in range(self.stream.n) if i not in row]
                log(self).warning(
                    f"mount sample at {stamp} ns never completed (mounts {missing} missing "
                    f"for idle_timeout = {patience:g} s); dropped, the gap is bridged",
                    throttle_duration_sec=1.0,
                )
                del self.pending[heapq.heappop(self.order)]
                continue
            del self.pending[heapq.heappop(self.order)]
            try:
                values = np.array([row[i] for i in range(self.stream.n)])
                messages = self.stream.push(stamp, values)
            except ValueError as exc:
                log(self).warning(f"mount sample ignored: {exc}", throttle_duration_sec=1.0)
                continue
            for out_topic, out in messages:
                self.publishers_by_topic[out_topic].publish(out)
            self.samples += 1

    def run(self, executor: Any, stop: StopFlag) -> int:
        idle = as_float(self.values, "idle_timeout")

        def streams_done(now: float) -> bool:
            self.process(now)
            return bool(self.samples) and now - self.last_input_wall > idle

        self.wait_for_recorders(executor, stop)
        self.listen()
        assert self.inputs is not None
        topics = self.input_topics
        serve(
            self.inputs, lambda i, m: self.on_mount(i, topics[i], m), executor, stop, streams_done
        )
        all_acked(self.data_publishers(), 0.3 if stop.requested else 3.0)
        log(self).info(
            f"mount streams done: {self.samples} samples ({self.stream.bridged} bridged)"
        )
        return 0


class CabSeatSimNode(_CabSeatNode):
    """Steps the shared cab-seat model and publishes each sample."""

    def __init__(self) -> None:
        super().__init__()
        if self.values["base_excitation"] == "mount_imu":  # set where _build did not look
            raise ConfigError(
                "base_excitation = 'mount_imu' is read before start-up from -p "
                "base_excitation:=mount_imu or a params file's /**, cab_seat_sim or "
                "/cab_seat_sim section; give it there"
            )
        check_fits("cab_seat_sim", held_run(self.twin, "base motion"))  # before it is made
        self.motion = self.twin.base_motion()
        self.stepper = self.twin.model.stepper(self.motion.dt, self.motion.displacement[0])
        self.sample_count = int(self.motion.time.size)
        log(self).info(
            f"scenario {self.twin.run_name}: {self.sample_count} samples at "
            f"{as_float(self.values, 'rate_hz'):g} Hz, real-time factor "
            f"{as_float(self.values, 'real_time_factor'):g}"
        )

    def prepare(self, k: int) -> list[tuple[Any, Any]]:
        q, qdot = self.motion.displacement, self.motion.velocity
        if k > 0:
            self.stepper.advance(q[k])
        z, zdot, zddot = self.stepper.outputs(q[k], qdot[k])
        return [
            (self.publishers_by_topic[topic], msg)
            for topic, msg in self.twin.live_messages(k, z, zdot, zddot, q[k], qdot[k])
        ]

    def run(self, executor: Any, stop: StopFlag) -> int:
        self.wait_for_recorders(executor, stop)
        return self.run_samples(executor, stop, self.motion.dt)


def _build(argv: list[str]) -> LiveNode:
    """The node of the base excitation the command line asks for (it checks it again)."""
    if ros_parameter(argv, "cab_seat_sim", "base_excitation") == "mount_imu":
        return MountImuNode()
    return CabSeatSimNode()


def main(args: list[str] | None = None) -> None:
    prefer_asynchronous_publication()
    run_node(INTERFACE, _build, args)


if __name__ == "__main__":
    main()
