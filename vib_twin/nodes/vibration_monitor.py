"""``vibration_monitor``: running vibration metrics of IMU topics on ``/diagnostics``.

Subscribes to the ``sensor_msgs/Imu`` topics in ``seat_topics`` (ISO 2631-1 Wk vertical, Wd
horizontal, 1 s running r.m.s. / MTVV, VDV so far, total power 0-50 Hz, A(8) against the EU
2002/44/EC action and limit values) and ``table_topics`` (1 s running r.m.s. against
``settling_band``), live or replayed, and publishes a ``diagnostic_msgs/DiagnosticArray``
with one status per topic every ``publish_period`` and once more when a stream goes quiet
for ``idle_timeout`` (its final metrics: those of ``vib-twin analyze`` on the same data).
A malformed, non-finite or out-of-order message is ignored with a throttled warning.
"""

from __future__ import annotations

import time
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.monitor import ImuMonitor, Level, MonitorReport, Profile
from vib_twin.config import ParameterKind, ParameterSpec, Schema, as_float
from vib_twin.errors import ConfigError
from vib_twin.nodes.common import LiveNode, StopFlag, log, run_node
from vib_twin.nodes.node_help import NodeInterface, NodeTopic
from vib_twin.ros_interface import INPUT_QOS, checked_acceleration, stamp, stamp_ns

DIAGNOSTICS_TOPIC = "/diagnostics"
DIAGNOSTICS_QOS = QoSProfile(depth=10)  # rclpy's default profile: reliable, volatile
# Physical bounds as the twins': waits up to an hour;
# a settling band from below the best seismic accelerometers' noise to 1 g.
SCHEMA = Schema(
    [
        ParameterSpec("seat_topics", ParameterKind.STRING_ARRAY, ["/seat/imu"]),
        ParameterSpec("table_topics", ParameterKind.STRING_ARRAY, ["none"]),
        ParameterSpec(
            "publish_period", ParameterKind.FLOAT, 1.0, "s", minimum=0.05, maximum=3600.0
        ),
        ParameterSpec("idle_timeout", ParameterKind.FLOAT, 1.0, "s", minimum=1e-3, maximum=3600.0),
        ParameterSpec("start_at_rest", ParameterKind.BOOL, True),
        ParameterSpec(
            "settling_band", ParameterKind.FLOAT, 1.6e-4, "m/s^2", minimum=1e-8, maximum=10.0
        ),
    ]
)


INTERFACE = NodeInterface(
    executable="vibration_monitor",
    summary=__doc__,
    schema=SCHEMA,
    publishes=[
        NodeTopic(
            DIAGNOSTICS_TOPIC,
            "diagnostic_msgs/msg/DiagnosticArray",
            DIAGNOSTICS_QOS,
            "one status per topic every publish_period, and a final one per stream",
        )
    ],
    subscribes=[
        NodeTopic("each topic of seat_topics", "sensor_msgs/msg/Imu", INPUT_QOS, "ISO 2631-1"),
        NodeTopic(
            "each topic of table_topics",
            "sensor_msgs/msg/Imu",
            INPUT_QOS,
            "settling against settling_band ('none': no table topic)",
        ),
    ],
)


class VibrationMonitorNode(LiveNode):
    def __init__(self) -> None:
        super().__init__("vibration_monitor", SCHEMA)
        band = as_float(self.values, "settling_band")
        rest = bool(self.values["start_at_rest"])
        self.monitors: dict[str, ImuMonitor] = {}
        for key, profile in (("seat_topics", Profile.SEAT), ("table_topics", Profile.TABLE)):
            topics = self.values[key]
            assert isinstance(topics, list)
            for topic in (str(t) for t in topics if t != "none"):
                if topic in self.monitors:
                    raise ConfigError(f"{key}: topic {topic} is given twice")
                self.monitors[topic] = ImuMonitor(topic, profile, rest, band)
                # INPUT_QOS: a monitor that lags (a replay at 4x, a loaded machine) catches up
                # from the reader's queue instead of reporting on a stream with holes
                self.create_subscription(Imu, topic, partial(self.on_imu, topic), INPUT_QOS)
        if not self.monitors:
            raise ConfigError("seat_topics and table_topics name no topic; give at least one")
        self.publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self.last_sample_wall = {t: 0.0 for t in self.monitors}
        self.final_sent: set[str] = set()
        self.rejected = 0

    def on_imu(self, topic: str, msg: Any) -> None:
        a = msg.linear_acceleration
        try:
            ns = stamp_ns(msg.header.stamp)
            x, y, z = checked_acceleration((float(a.x), float(a.y), float(a.z)))
            self.monitors[topic].add(ns, (x, y, z))
        except ValueError as exc:
            self.rejected += 1
            log(self).warning(f"{topic}: message ignored: {exc}", throttle_duration_sec=1.0)
            return
        self.last_sample_wall[topic] = time.monotonic()
        self.final_sent.discard(topic)

    def status(self, topic: str) -> DiagnosticStatus:
        monitor = self.monitors[topic]
        try:
            report = monitor.report()
        except AnalysisError as exc:  # e.g. a gap in the stamps: say so, keep running
            report = MonitorReport(Level.ERROR, str(exc), {"samples": float(len(monitor.stamps))})
        return DiagnosticStatus(
            level=bytes([int(report.level)]),
            name=f"vibration_monitor: {topic}",
            message=report.message,
            hardware_id=topic,
            # a number's exact text (repr round-trips): a reader gets the computed float
            values=[
                KeyValue(key=k, value=v if isinstance(v, str) else repr(float(v)))
                for k, v in report.values.items()
            ],
        )

    def publish(self, topics: list[str]) -> None:
        if not topics:
            return
        msg = DiagnosticArray()
        msg.header.stamp = stamp(self.get_clock().now().nanoseconds)
        msg.status = [self.status(t) for t in topics]
        self.publisher.publish(msg)

    def idle_topics(self, now: float) -> list[str]:
        """Streams that went quiet: their final report is due (once)."""
        idle = as_float(self.values, "idle_timeout")
        return [
            t
            for t, last in self.last_sample_wall.items()
            if last > 0 and now - last > idle and t not in self.final_sent
        ]

    def run(self, executor: Any, stop: StopFlag) -> int:
        period = as_float(self.values, "publish_period")
        next_publish = time.monotonic() + period
        while not stop.requested:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            final = self.idle_topics(now)
            if final:
                self.publish(final)
                self.final_sent.update(final)
                for topic in final:
                    samples = len(self.monitors[topic].stamps)
                    log(self).info(f"{topic}: stream ended, final report sent ({samples} samples)")
            if now >= next_publish:
                active = [t for t in self.monitors if t not in self.final_sent]
                self.publish([t for t in active if self.monitors[t].stamps])
                next_publish = now + period
        return 0


def main(args: list[str] | None = None) -> None:
    run_node(INTERFACE, lambda _: VibrationMonitorNode(), args)


if __name__ == "__main__":
    main()
