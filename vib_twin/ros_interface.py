"""ROS 2 message construction and QoS shared by the live nodes and the offline bag writer.

Both paths build the very same message objects here, so a bag written offline and one
recorded from the live graph hold the same fields.
"""

from __future__ import annotations

import array
import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from vib_twin.errors import VibTwinError
from vib_twin.models.linear import FloatArray

# Sensor streams: reliable so a recorder loses nothing; 1 s of history at 1 kHz absorbs
# a subscriber's hiccup without blocking the simulation. (A 10 s history was tried: Fast
# DDS then lost samples in as-fast-as-possible bursts and shut down slower; measured.)
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Inputs a node must not lose while it lags (a twin fed by a replayed field record): the
# middleware holds 10 s at 1 kHz in the reader's queue, outside Python, whatever the load.
INPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Once-per-run data (configuration, planned trajectories): late joiners still get it.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
CONFIG_TOPIC = "/vib_twin/config"


@dataclass(frozen=True)
class TopicSpec:
    """A topic a twin publishes: name, ROS type name and QoS."""

    name: str
    msgtype: str  # e.g. "sensor_msgs/msg/Imu"
    qos: QoSProfile


def message_class(msgtype: str) -> Any:
    """The Python class of a ROS type name like ``sensor_msgs/msg/Imu``."""
    package, _, name = msgtype.replace("/msg/", "/").partition("/")
    try:
        module = importlib.import_module(f"{package}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise VibTwinError(
            f"message type '{msgtype}' is not available in this ROS 2 installation"
        ) from None


def stamp(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds (no float rounding)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(t: Time) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def clock_message(ns: int) -> Clock:
    return Clock(clock=stamp(ns))


def config_message(text: str) -> String:
    return String(data=text)


def imu_message(
    ns: int,
    frame_id: str,
    orientation_xyzw: FloatArray,
    angular_velocity: FloatArray,
    linear_acceleration: FloatArray,
    variances: tuple[float, float, float],
) -> Imu:
    """sensor_msgs/Imu per REP-145: specific force incl. gravity, rates, orientation.

    ``variances`` = (orientation, angular velocity, linear acceleration), put on the
    diagonals of the covariances.
    """
    msg = Imu()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = frame_id
    o = msg.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in orientation_xyzw)
    w = msg.angular_velocity
    w.x, w.y, w.z = (float(v) for v in angular_velocity)
    a = msg.linear_acceleration
    a.x, a.y, a.z = (float(v) for v in linear_acceleration)
    var_o, var_w, var_a = variances
    msg.orientation_covariance = np.diag([var_o] * 3).ravel()
    msg.angular_velocity_covariance = np.diag([var_w] * 3).ravel()
    msg.linear_acceleration_covariance = np.diag([var_a] * 3).ravel()
    return msg


Values = Sequence[float] | FloatArray


def joint_state_message(
    ns: int,
    names: tuple[str, ...],
    position: Values,
    velocity: Values,
    effort: Values | None = None,
    frame_id: str = "",
) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    if effort is not None:
        msg.effort = [float(v) for v in effort]
    return msg


def message_to_dict(msg: Any) -> Any:
    """A message as plain Python data (the YAML form ``ros2 topic pub`` takes)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {
            name: message_to_dict(getattr(msg, name)) for name in msg.get_fields_and_field_types()
        }
    if isinstance(msg, np.ndarray):
        return [message_to_dict(v) for v in msg.tolist()]
    if isinstance(msg, list | tuple | array.array):
        return [message_to_dict(v) for v in msg]
    if isinstance(msg, np.generic):
        return msg.item()
    return msg
