"""CDR bytes of many ROS 2 messages at once, for topics whose message layout is fixed.

ROS 2 Jazzy serializes plain CDR, little endian (XCDR1, what rmw_fastrtps and rosbags write):
a 4-byte encapsulation header ``00 01 00 00``, then the fields in order, each primitive aligned
to its own size counted from the end of that header; a string is a uint32 byte count that
includes the terminating NUL, the UTF-8 bytes and the NUL; a sequence is a uint32 element count
and the elements (aligned only when there is at least one). Once a topic's frame id, joint
names and array lengths are fixed, all its messages have one size and keep every value at one
offset: a numpy structured dtype with the fields at those offsets (itemsize = message size)
describes them all, and N messages are an (N,) array of it: the constant bytes (header, string
counts and text, sequence counts) copied in from a template, the values assigned a column at
a time.

Padding bytes are zero, as rosbags writes them. rmw_fastrtps (``rclpy.serialization.
serialize_message``) leaves them as they were in its newly allocated buffer, and its size
estimate counts alignment before an empty float64 sequence that it then never writes, so a
JointState without effort comes out 4 bytes longer there, ending in leftover bytes that
rosbags' deserializer refuses. The bytes here equal rosbags' ``serialize_cdr`` exactly and
rclpy's in every byte that is not padding (tested).

The values a measured sample can take (:data:`SAMPLE_LIMITS`, by field) are here too: the
bag reader checks every sample it decodes against them, a column at a time or a message at
a time (:func:`unmeasured_sample`).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from operator import attrgetter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vib_twin.bag.errors import BagError

ENCAPSULATION = b"\x00\x01\x00\x00"  # representation CDR_LE, no options
NS_PER_S = 1_000_000_000
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1

Rows = NDArray[np.void]  # (N,) structured: one CDR message per element


@dataclass(frozen=True)
class CdrLayout:
    """Where the values of one fixed-layout message type sit in its CDR bytes.

    ``dtype`` has a field per value (``sec``, ``nanosec`` of the header stamp, then the
    message's numbers by their ROS field names) at its byte offset; ``template`` holds the
    bytes that are the same in every message; ``padding`` marks the alignment bytes.
    """

    msgtype: str
    dtype: np.dtype[np.void]
    template: NDArray[np.uint8]
    padding: NDArray[np.bool_]

    @property
    def size(self) -> int:
        return int(self.dtype.itemsize)

    def empty(self, n: int) -> Rows:
        """``n`` messages holding the template bytes; the caller assigns the values."""
        rows = np.empty(n, dtype=self.dtype)
        row_bytes(rows)[:] = self.template
        return rows


def row_bytes(rows: Rows) -> NDArray[np.uint8]:
    """The bytes of ``n`` messages as an (n, message size) array (a view, not a copy)."""
    return rows.view(np.uint8).reshape(len(rows), rows.dtype.itemsize)


class _LayoutBuilder:
    """Appends CDR fields one after the other, tracking alignment from the header's end."""

    def __init__(self, msgtype: str) -> None:
        self.msgtype = msgtype
        self.data = bytearray(ENCAPSULATION)
        self.padding: list[int] = []
        self.names: list[str] = []
        self.formats: list[str | tuple[str, tuple[int]]] = []
        self.offsets: list[int] = []

    def _align(self, size: int) -> None:
        pad = -(len(self.data) - len(ENCAPSULATION)) % size
        self.padding.extend(range(len(self.data), len(self.data) + pad))
        self.data.extend(bytes(pad))

    def value(self, name: str, kind: str, count: int | None = None) -> None:
        """A primitive (or an array of ``count``) that varies from message to message."""
        size = np.dtype(kind).itemsize
        self._align(size)
        self.names.append(name)
        self.formats.append(kind if count is None else (kind, (count,)))
        self.offsets.append(len(self.data))
        self.data.extend(bytes(size * (1 if count is None else count)))

    def uint32(self, number: int) -> None:
        self._align(4)
        self.data.extend(struct.pack("<I", number))

    def string(self, text: str) -> None:
        encoded = text.encode("utf-8") + b"\x00"
        self.uint32(len(encoded))
        self.data.extend(encoded)

    def header(self, frame_id: str) -> None:
        """std_msgs/Header: builtin_interfaces/Time stamp, then the frame id."""
        self.value("sec", "<i4")
        self.value("nanosec", "<u4")
        self.string(frame_id)

    def float64_sequence(self, name: str, length: int) -> None:
        self.uint32(length)
        if length:
            self.value(name, "<f8", length)

    def build(self) -> CdrLayout:
        dtype = np.dtype(
            {
                "names": self.names,
                "formats": self.formats,
                "offsets": self.offsets,
                "itemsize": len(self.data),
            }
        )
        padding = np.zeros(len(self.data), dtype=np.bool_)
        padding[self.padding] = True
        return CdrLayout(
            self.msgtype, dtype, np.frombuffer(bytes(self.data), dtype=np.uint8), padding
        )


def clock_layout() -> CdrLayout:
    """rosgraph_msgs/Clock: fields ``sec``, ``nanosec``."""
    b = _LayoutBuilder("rosgraph_msgs/msg/Clock")
    b.value("sec", "<i4")
    b.value("nanosec", "<u4")
    return b.build()


def imu_layout(frame_id: str) -> CdrLayout:
    """sensor_msgs/Imu of one frame: the stamp, ``orientation`` (x, y, z, w),
    ``angular_velocity``, ``linear_acceleration`` and their ``*_covariance`` (9, row-major)."""
    b = _LayoutBuilder("sensor_msgs/msg/Imu")
    b.header(frame_id)
    b.value("orientation", "<f8", 4)
    b.value("orientation_covariance", "<f8", 9)
    b.value("angular_velocity", "<f8", 3)
    b.value("angular_velocity_covariance", "<f8", 9)
    b.value("linear_acceleration", "<f8", 3)
    b.value("linear_acceleration_covariance", "<f8", 9)
    return b.build()


def wrench_stamped_layout(frame_id: str) -> CdrLayout:
    """geometry_msgs/WrenchStamped of one frame: the stamp, ``force`` and ``torque`` (x, y, z)."""
    b = _LayoutBuilder("geometry_msgs/msg/WrenchStamped")
    b.header(frame_id)
    b.value("force", "<f8", 3)
    b.value("torque", "<f8", 3)
    return b.build()


def joint_state_layout(
    names: Sequence[str],
    n_position: int,
    n_velocity: int,
    n_effort: int,
    frame_id: str = "",
) -> CdrLayout:
    """sensor_msgs/JointState of fixed joint names and array lengths: the stamp and
    ``position``, ``velocity``, ``effort`` (a field only where the length is not 0)."""
    b = _LayoutBuilder("sensor_msgs/msg/JointState")
    b.header(frame_id)
    b.uint32(len(names))
    for name in names:
        b.string(name)
    b.float64_sequence("position", n_position)
    b.float64_sequence("velocity", n_velocity)
    b.float64_sequence("effort", n_effort)
    return b.build()


def set_stamps(rows: Rows, stamp_ns: NDArray[np.int64], what: str) -> None:
    """builtin_interfaces/Time fields ``sec``, ``nanosec`` from integer nanoseconds (floor
    division, so a negative time has a positive nanosec, as ``ros_interface.stamp``)."""
    sec, nanosec = np.divmod(np.asarray(stamp_ns, dtype=np.int64), NS_PER_S)
    if sec.size and (int(sec.min()) < INT32_MIN or int(sec.max()) > INT32_MAX):
        raise BagError(
            f"{what}: stamps from {int(sec.min())} s to {int(sec.max())} s do not fit "
            "builtin_interfaces/Time (int32 seconds)"
        )
    rows["sec"] = sec
    rows["nanosec"] = nanosec


# --------------------------------------------------------------------------- samples

# What a measured sample can be: field -> (largest magnitude, unit, why). Beyond it no
# sensor or machine reports (NaN and inf neither), so a value past it is a fault, refused
# by name wherever a bag's samples are read; within it every square and sum the analyses
# form stays finite (1e9 squared, times 1e12 samples, is far below float64's 1.8e308).
SAMPLE_LIMITS: dict[str, tuple[float, str, str]] = {
    "orientation": (1.001, "", ": a unit quaternion's components, with rounding"),
    "angular_velocity": (1e5, "rad/s", ": beyond any gyroscope's range"),
    "linear_acceleration": (1e6, "m/s^2", ", about 100,000 g: beyond any accelerometer's range"),
    "position": (1e9, "m or rad", ""),
    "velocity": (1e6, "m/s or rad/s", ""),
    "effort": (1e9, "N or N*m", ""),
    "force": (1e9, "N", ""),
    "torque": (1e9, "N*m", ""),
}
# message type -> its sample fields: (attribute path, components; None: named by m.name)
MESSAGE_SAMPLES: dict[str, tuple[tuple[str, str | None], ...]] = {
    "sensor_msgs/msg/Imu": (
        ("orientation", "xyzw"),
        ("angular_velocity", "xyz"),
        ("linear_acceleration", "xyz"),
    ),
    "sensor_msgs/msg/JointState": (("position", None), ("velocity", None), ("effort", None)),
    "geometry_msgs/msg/WrenchStamped": (("wrench.force", "xyz"), ("wrench.torque", "xyz")),
    "geometry_msgs/msg/Wrench": (("force", "xyz"), ("torque", "xyz")),
}


def not_measured(kind: str, field: str, value: float) -> str:
    """Why ``value`` of ``field`` (``linear_acceleration.z``, of a SAMPLE_LIMITS ``kind``)
    is no measured sample."""
    limit, unit, why = SAMPLE_LIMITS[kind]
    bound = f"±{limit:g} {unit}".rstrip()
    return f"{field} is {value!r}, not a measured value (valid: finite, within {bound}{why})"


def unmeasured_sample(msgtype: str, message: Any) -> tuple[str, str, float] | None:
    """The first sample of a decoded message that no sensor reports (NaN, inf, past
    SAMPLE_LIMITS), as (its kind, field.component, value); None when every one is valid."""
    for path, components in MESSAGE_SAMPLES.get(msgtype, ()):
        kind = path.rsplit(".", 1)[-1]
        limit = SAMPLE_LIMITS[kind][0]
        value = attrgetter(path)(message)
        named: Iterable[tuple[str, float]] = (
            zip(message.name, value, strict=False)
            if components is None
            else ((c, getattr(value, c)) for c in components)
        )
        for name, v in named:
            if not abs(v) <= limit:  # NaN compares False
                return kind, f"{path}.{name}", float(v)
    return None
