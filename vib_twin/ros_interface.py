"""ROS 2 message construction and QoS shared by the live nodes and the offline bag writer.

Both paths build the very same message objects here, so a bag written offline and one
recorded from the live graph hold the same fields.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from numpy.typing import NDArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from vib_twin.bag.cdr import SAMPLE_LIMITS
from vib_twin.errors import VibTwinError

FloatArray = NDArray[np.float64]  # as vib_twin.models.linear's, without importing the models
Values = Sequence[float] | FloatArray


def reliable_qos(
    depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE
) -> QoSProfile:
    """Reliable, keep last ``depth``: every profile vib_twin offers or asks for."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
    )


# Sensor streams: reliable so a recorder loses nothing; 1 s of history at 1 kHz absorbs
# a subscriber's hiccup without blocking the simulation. (A 10 s history was tried: Fast
# DDS then lost samples in as-fast-as-possible bursts and shut down slower; measured.)
SENSOR_QOS = reliable_qos(1000)
# Inputs a node must not lose while it lags (a twin fed by a replayed field record): the
# middleware holds 10 s at 1 kHz in the reader's queue, outside Python, whatever the load.
INPUT_QOS = reliable_qos(10000)
# Once-per-run data (configuration, planned trajectories): late joiners still get it.
LATCHED_QOS = reliable_qos(1, DurabilityPolicy.TRANSIENT_LOCAL)
CONFIG_TOPIC = "/vib_twin/config"
# Largest |linear_acceleration| (m/s^2) a received Imu may carry: the bound the bag reader
# holds a recorded sample to (1e5 g, beyond shock accelerometers). Above it a sample is
# corrupt, and a finite 1e308 would still overflow a twin's state or a monitor's sums of
# squares for the rest of the run.
MAX_ACCELERATION = SAMPLE_LIMITS["linear_acceleration"][0]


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


def checked_acceleration(values: tuple[float, ...]) -> tuple[float, ...]:
    """``values`` (m/s^2) if finite and within MAX_ACCELERATION, else ValueError saying so."""
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"non-finite linear_acceleration {values!r}")
    if any(abs(v) > MAX_ACCELERATION for v in values):
        raise ValueError(
            f"linear_acceleration {values!r} m/s^2 is beyond {MAX_ACCELERATION:g} m/s^2 (1e5 g): "
            "a corrupt sample"
        )
    return values


def stamp_ns(t: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time; ValueError if ``nanosec`` is not in
    [0, 1e9) (the field's definition): such a stamp comes from a broken publisher, and read
    as sec + nanosec it could alias a valid stamp (sec 0, nanosec 1.5e9 = sec 1 + 0.5e9)."""
    nanosec = int(t.nanosec)
    if not 0 <= nanosec < 1_000_000_000:
        raise ValueError(f"stamp sec = {t.sec}, nanosec = {nanosec}: nanosec must be < 1e9")
    return int(t.sec) * 1_000_000_000 + nanosec


def clock_message(ns: int) -> Clock:
    return Clock(clock=stamp(ns))


def config_message(text: str) -> String:
    return String(data=text)


# --- Messages as columns ------------------------------------------------------------------
# Row k of a topic's columns is its message k. Offline runs encode whole columns at once
# (vib_twin.bag.encode, one CDR layout per kind); the live nodes publish ``message(k)`` of
# one-row columns, built by the same twin code: one definition of every message's fields.

StampArray = NDArray[np.int64]


@dataclass(frozen=True)
class _Columns:
    """Row k of each array is message k, stamped ``stamp_ns[k]``."""

    stamp_ns: StampArray

    def __post_init__(self) -> None:
        for f in fields(self)[1:]:
            values = getattr(self, f.name)
            if isinstance(values, np.ndarray) and (values.ndim != 2 or len(values) != len(self)):
                raise VibTwinError(
                    f"{type(self).__name__}: {f.name} has shape {values.shape}; expected "
                    f"({len(self)}, width), one row per stamp"
                )

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass(frozen=True)
class ClockColumns(_Columns):
    """rosgraph_msgs/Clock at every stamp (message k = ``clock_message(stamp_ns[k])``)."""

    msgtype: ClassVar[str] = "rosgraph_msgs/msg/Clock"

    def message(self, k: int) -> Clock:
        return clock_message(int(self.stamp_ns[k]))


@dataclass(frozen=True)
class ImuColumns(_Columns):
    """sensor_msgs/Imu of one frame: row k of each array is message k."""

    msgtype: ClassVar[str] = "sensor_msgs/msg/Imu"
    frame_id: str
    orientation_xyzw: FloatArray  # (N, 4)
    angular_velocity: FloatArray  # (N, 3)
    linear_acceleration: FloatArray  # (N, 3)
    variances: tuple[float, float, float]  # orientation, angular velocity, linear acceleration

    def message(self, k: int) -> Imu:
        """Per REP-145: specific force incl. gravity, rates, orientation; the variances on
        the covariances' diagonals."""
        msg = Imu()
        msg.header.stamp = stamp(int(self.stamp_ns[k]))
        msg.header.frame_id = self.frame_id
        o = msg.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in self.orientation_xyzw[k])
        w = msg.angular_velocity
        w.x, w.y, w.z = (float(v) for v in self.angular_velocity[k])
        a = msg.linear_acceleration
        a.x, a.y, a.z = (float(v) for v in self.linear_acceleration[k])
        var_o, var_w, var_a = self.variances
        msg.orientation_covariance = np.diag([var_o] * 3).ravel()
        msg.angular_velocity_covariance = np.diag([var_w] * 3).ravel()
        msg.linear_acceleration_covariance = np.diag([var_a] * 3).ravel()
        return msg


@dataclass(frozen=True)
class JointStateColumns(_Columns):
    """sensor_msgs/JointState of fixed joints: row k of each array is message k; no
    ``effort`` means messages without effort."""

    msgtype: ClassVar[str] = "sensor_msgs/msg/JointState"
    names: tuple[str, ...]
    position: FloatArray  # (N, joints)
    velocity: FloatArray  # (N, joints)
    effort: FloatArray | None = None  # (N, joints)
    frame_id: str = ""

    def message(self, k: int) -> JointState:
        msg = JointState()
        msg.header.stamp = stamp(int(self.stamp_ns[k]))
        msg.header.frame_id = self.frame_id
        msg.name = list(self.names)
        msg.position = [float(v) for v in self.position[k]]
        msg.velocity = [float(v) for v in self.velocity[k]]
        if self.effort is not None:
            msg.effort = [float(v) for v in self.effort[k]]
        return msg


@dataclass(frozen=True)
class WrenchColumns(_Columns):
    """geometry_msgs/WrenchStamped of one frame: row k of each array is message k."""

    msgtype: ClassVar[str] = "geometry_msgs/msg/WrenchStamped"
    frame_id: str
    force: FloatArray  # (N, 3)
    torque: FloatArray  # (N, 3)

    def message(self, k: int) -> WrenchStamped:
        msg = WrenchStamped()
        msg.header.stamp = stamp(int(self.stamp_ns[k]))
        msg.header.frame_id = self.frame_id
        f, m = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z = (float(v) for v in self.force[k])
        m.x, m.y, m.z = (float(v) for v in self.torque[k])
        return msg


MessageColumns = ClockColumns | ImuColumns | JointStateColumns | WrenchColumns


def rows(columns: MessageColumns, start: int, stop: int) -> MessageColumns:
    """Messages ``start`` .. ``stop - 1`` of ``columns`` (views of its arrays)."""
    parts: dict[str, Any] = {
        f.name: value[start:stop]
        for f in fields(columns)
        if isinstance(value := getattr(columns, f.name), np.ndarray)
    }
    return replace(columns, **parts)
