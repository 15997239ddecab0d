"""Reading vib_twin bags into arrays (streaming, one topic at a time)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import ReaderError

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


def read_imu(bag: Path, topic: str) -> ImuSeries:
    stamps, ori, gyro, acc = [], [], [], []
    for _, m in messages(bag, topic):
        stamps.append(_ns(m.header.stamp))
        o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
        ori.append((o.x, o.y, o.z, o.w))
        gyro.append((w.x, w.y, w.z))
        acc.append((a.x, a.y, a.z))
    return ImuSeries(
        np.array(stamps, dtype=np.int64),
        np.array(ori, dtype=float).reshape(-1, 4),
        np.array(gyro, dtype=float).reshape(-1, 3),
        np.array(acc, dtype=float).reshape(-1, 3),
    )


def read_joint_states(bag: Path, topic: str) -> JointStateSeries:
    """Every message of a JointState topic; the joints must stay the same throughout."""
    stamps, pos, vel, eff = [], [], [], []
    names: tuple[str, ...] | None = None
    for i, (_, m) in enumerate(messages(bag, topic)):
        if names is None:
            names = tuple(m.name)
        elif tuple(m.name) != names:
            raise BagError(f"bag {bag}: {topic} message {i} names {list(m.name)}, not {names}")
        stamps.append(_ns(m.header.stamp))
        pos.append(np.asarray(m.position, dtype=float))
        vel.append(np.asarray(m.velocity, dtype=float))
        eff.append(np.asarray(m.effort, dtype=float))
    n = len(stamps)
    return JointStateSeries(
        np.array(stamps, dtype=np.int64),
        names or (),
        np.array(pos, dtype=float).reshape(n, -1) if n else np.zeros((0, 0)),
        np.array(vel, dtype=float).reshape(n, -1) if n else np.zeros((0, 0)),
        np.array(eff, dtype=float).reshape(n, -1) if n else np.zeros((0, 0)),
    )


def read_config(bag: Path) -> dict[str, Any] | None:
    """The run description a twin records on /vib_twin/config, if the bag has it."""
    if CONFIG_TOPIC not in topics(bag):
        return None
    for _, m in messages(bag, CONFIG_TOPIC):
        loaded = yaml.safe_load(m.data)
        return loaded if isinstance(loaded, dict) else None
    return None
