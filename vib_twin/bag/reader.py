"""Reading vib_twin bags into arrays (streaming, one topic at a time)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import ReaderError

from vib_twin.bag.cdr import CdrLayout, imu_layout, joint_state_layout
from vib_twin.bag.errors import BagError
from vib_twin.bag.writer import typestore
from vib_twin.models.linear import FloatArray
from vib_twin.ros_interface import message_class

CONFIG_TOPIC = "/vib_twin/config"


@dataclass(frozen=True)
class ImuSeries:
    stamp_ns: NDArray[np.int64]
    orientation: FloatArray  # (N, 4) x, y, z, w
    angular_velocity: FloatArray  # (N, 3) rad/s
    linear_acceleration: FloatArray  # (N, 3) m/s^2, specific force incl. gravity


@dataclass(frozen=True)
class JointStateSeries:
    stamp_ns: NDArray[np.int64]
    names: tuple[str, ...]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray  # (N, 0) where the messages carry no effort


def _open(bag: Path) -> AnyReader:
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"bag {bag} does not exist")
    try:
        reader = AnyReader([bag], default_typestore=typestore())
        reader.open()
    except (ReaderError, Exception) as exc:  # rosbags raises several types on bad bags
        raise BagError(f"bag {bag} cannot be read: {exc}") from None
    return reader


def topics(bag: Path) -> dict[str, tuple[str, int]]:
    """topic -> (message type, count)."""
    reader = _open(bag)
    try:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    finally:
        reader.close()


def messages(bag: Path, topic: str) -> Iterator[tuple[int, Any]]:
    """(bag timestamp ns, decoded message) of one topic, in bag order."""
    reader = _open(bag)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            have = sorted({c.topic for c in reader.connections})
            raise BagError(f"bag {bag} has no topic {topic}; it has {have}")
        # rclpy's own deserialiser: rosbags' is stricter than the ROS middleware and
        # refuses the trailing alignment bytes rmw_fastrtps writes after some messages.
        cls = message_class(conns[0].msgtype)
        for _, t, raw in reader.messages(connections=conns):
            yield t, deserialize_message(bytes(raw), cls)
    finally:
        reader.close()


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


CHUNK = 16_384  # raw messages decoded at once: bounds the raw bytes held in memory
IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"


def raw_messages(bag: Path, wanted: Sequence[str]) -> Iterator[tuple[str, str, bytes]]:
    """(topic, message type, CDR bytes) of the wanted topics in bag order, one pass."""
    reader = _open(bag)
    try:
        conns = [c for c in reader.connections if c.topic in wanted]
        missing = sorted(set(wanted) - {c.topic for c in conns})
        if missing:
            have = sorted({c.topic for c in reader.connections})
            raise BagError(f"bag {bag} has no topic {missing[0]}; it has {have}")
        for conn, _, raw in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, raw
    finally:
        reader.close()


class _TopicRows:
    """One Imu or JointState topic's messages as rows of its CDR layout (:mod:`cdr`).

    The layout (frame id, joint names, array lengths) is the first message's. A chunk of
    messages that all have it (the same constant bytes; rmw_fastrtps may append alignment
    bytes) is viewed as a structured array at once, with no per-message decoding; any other
    chunk is decoded message by message into the same rows, so every valid bag reads.
    """

    def __init__(self, bag: Path, topic: str, msgtype: str) -> None:
        if msgtype not in (IMU, JOINT_STATE):
            raise BagError(f"bag {bag}: {topic} is {msgtype}, not {IMU} or {JOINT_STATE}")
        self.bag, self.topic, self.msgtype = bag, topic, msgtype
        self.cls = message_class(msgtype)
        self.layout: CdrLayout | None = None
        self.names: tuple[str, ...] = ()
        self.pending: list[bytes] = []
        self.chunks: list[dict[str, NDArray[Any]]] = []  # per chunk: stamps + value fields
        self.count = 0

    def add(self, raw: bytes) -> None:
        if self.layout is None:
            self._take_layout(deserialize_message(raw, self.cls))
        self.pending.append(raw)
        if len(self.pending) >= CHUNK:
            self._flush()

    def column(self, name: str) -> NDArray[Any] | None:
        """One column over every message in bag order: ``stamp_ns`` (int64) or a value
        field (N, width); None when the topic has no message or no such field."""
        self._flush()
        parts = [chunk[name] for chunk in self.chunks if name in chunk]
        return np.concatenate(parts) if parts and len(parts) == len(self.chunks) else None

    def _take_layout(self, m: Any) -> None:
        if self.msgtype == IMU:
            self.layout = imu_layout(m.header.frame_id)
        else:
            self.names = tuple(m.name)
            self.layout = joint_state_layout(
                self.names, len(m.position), len(m.velocity), len(m.effort), m.header.frame_id
            )
        varying = np.zeros(self.layout.size, dtype=np.bool_)
        for name in self.layout.dtype.names or ():
            field = self.layout.dtype.fields[name]  # type: ignore[index]
            varying[field[1] : field[1] + field[0].itemsize] = True
        self.constant = ~(varying | self.layout.padding)

    def _flush(self) -> None:
        if not self.pending or self.layout is None:
            return
        raws, self.pending = self.pending, []
        size = self.layout.size
        rows = None
        if all(len(r) >= size for r in raws):
            same_size = all(len(r) == size for r in raws)
            joined = b"".join(raws) if same_size else b"".join(r[:size] for r in raws)
            candidate = np.frombuffer(joined, dtype=self.layout.dtype)
            constant = candidate.view(np.uint8).reshape(len(raws), size)[:, self.constant]
            if np.all(constant == self.layout.template[self.constant]):
                rows = candidate
        if rows is None:
            rows = self._one_by_one(raws)
        # keep the stamps and values only: a row also holds covariances, strings, padding
        columns: dict[str, NDArray[Any]] = {"stamp_ns": _stamps(rows)}
        for name in rows.dtype.names or ():
            if name not in ("sec", "nanosec") and not name.endswith("_covariance"):
                columns[name] = np.array(rows[name], dtype=np.float64).reshape(rows.size, -1)
        self.chunks.append(columns)
        self.count += len(raws)

    def _one_by_one(self, raws: list[bytes]) -> NDArray[np.void]:
        if self.layout is None:
            raise BagError(f"bag {self.bag}: {self.topic}: no layout before the first message")
        rows = self.layout.empty(len(raws))
        for i, raw in enumerate(raws):
            m = deserialize_message(raw, self.cls)
            rows[i]["sec"], rows[i]["nanosec"] = m.header.stamp.sec, m.header.stamp.nanosec
            if self.msgtype == IMU:
                o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
                rows[i]["orientation"] = (o.x, o.y, o.z, o.w)
                rows[i]["angular_velocity"] = (w.x, w.y, w.z)
                rows[i]["linear_acceleration"] = (a.x, a.y, a.z)
                continue
            index = self.count + i
            if tuple(m.name) != self.names:
                raise BagError(
                    f"bag {self.bag}: {self.topic} message {index} names {list(m.name)}, "
                    f"not {self.names}"
                )
            for field in ("position", "velocity", "effort"):
                values = np.asarray(getattr(m, field), dtype=float)
                have = self.layout.dtype.fields.get(field)  # type: ignore[union-attr]
                width = 0 if have is None else have[0].shape[0]
                if values.size != width:
                    raise BagError(
                        f"bag {self.bag}: {self.topic} message {index} has {values.size} "
                        f"{field} values, the first message {width}"
                    )
                if width:
                    rows[i][field] = values
        return rows


def _stamps(rows: NDArray[np.void]) -> NDArray[np.int64]:
    stamps: NDArray[np.int64] = rows["sec"].astype(np.int64) * 1_000_000_000
    return stamps + rows["nanosec"].astype(np.int64)


def _column(decoder: _TopicRows | None, name: str, width: int) -> NDArray[Any]:
    """A decoded column, or an empty one of ``width`` (stamps: 1-D) for a topic without
    messages; a JointState field its messages do not carry is (N, 0)."""
    if name == "stamp_ns":
        stamps = None if decoder is None else decoder.column(name)
        return np.zeros(0, dtype=np.int64) if stamps is None else stamps
    values = None if decoder is None else decoder.column(name)
    if values is not None:
        return values
    n = 0 if decoder is None else decoder.count
    return np.zeros((n, width if n == 0 else 0))


def read_topic_rows(bag: Path, topics: Sequence[str]) -> dict[str, _TopicRows]:
    """Several Imu/JointState topics in one pass over the bag."""
    decoders: dict[str, _TopicRows] = {}
    for topic, msgtype, raw in raw_messages(bag, topics):
        decoder = decoders.get(topic)
        if decoder is None:
            decoder = decoders[topic] = _TopicRows(Path(bag), topic, msgtype)
        decoder.add(bytes(raw))
    return decoders


def read_imus(bag: Path, topics: Sequence[str]) -> dict[str, ImuSeries]:
    """Imu topics of a bag, read in one pass (vectorised decoding)."""
    decoders = read_topic_rows(bag, topics)
    return {
        topic: ImuSeries(
            _column(decoders.get(topic), "stamp_ns", 0),
            _column(decoders.get(topic), "orientation", 4),
            _column(decoders.get(topic), "angular_velocity", 3),
            _column(decoders.get(topic), "linear_acceleration", 3),
        )
        for topic in topics
    }


def read_imu(bag: Path, topic: str) -> ImuSeries:
    return read_imus(bag, [topic])[topic]


def read_joint_states(bag: Path, topic: str) -> JointStateSeries:
    """Every message of a JointState topic; the joints must stay the same throughout."""
    decoder = read_topic_rows(bag, [topic]).get(topic)
    return JointStateSeries(
        _column(decoder, "stamp_ns", 0),
        decoder.names if decoder is not None else (),
        _column(decoder, "position", 0),
        _column(decoder, "velocity", 0),
        _column(decoder, "effort", 0),
    )


def read_config(bag: Path) -> dict[str, Any] | None:
    """The run description a twin records on /vib_twin/config, if the bag has it."""
    if CONFIG_TOPIC not in topics(bag):
        return None
    for _, m in messages(bag, CONFIG_TOPIC):
        loaded = yaml.safe_load(m.data)
        return loaded if isinstance(loaded, dict) else None
    return None
