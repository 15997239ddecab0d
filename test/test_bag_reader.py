"""The bag reader's vectorised decoding against rclpy's message-by-message route."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from vib_twin.bag import reader
from vib_twin.bag.errors import BagError
from vib_twin.bag.reader import Bag
from vib_twin.bag.writer import BagWriter
from vib_twin.ros_interface import ImuColumns, JointStateColumns


def _imu(ns: int, frame: str, k: float) -> bytes:
    quat = np.array([0.0, np.sin(k / 10), 0.0, np.cos(k / 10)])
    msg = ImuColumns(np.array([ns]), frame, quat[None], np.array([[k, -k, 2 * k]]),
                     np.array([[0.1, 0.2, 9.8 + k]]), (1e-6, 1e-6, 1e-4)).message(0)  # fmt: skip
    return bytes(serialize_message(msg))


def _write(bag: Path, messages: list[tuple[str, str, int, bytes]]) -> None:
    with BagWriter(bag) as writer:
        for topic, msgtype, ns, data in messages:
            if not writer.has_topic(topic):
                writer.add_topic(topic, msgtype)
            writer.write(topic, ns, data)


def test_imu_frames_changing_mid_topic_still_read_exactly(tmp_path: Path) -> None:
    # rclpy serialises with uninitialised padding and a frame change moves every offset:
    # the chunk is not one layout, and the reader decodes it message by message
    frames = ["seat_link"] * 5 + ["a_much_longer_frame_name"] * 5 + ["x"] * 3
    bag = tmp_path / "imu"
    _write(bag, [("/imu", reader.IMU, 1_000 * i, _imu(1_000 * i, f, i)) for i, f in
                 enumerate(frames)])  # fmt: skip
    with Bag(bag) as opened:
        series = opened.imu("/imu")
    k = np.arange(len(frames), dtype=float)
    np.testing.assert_array_equal(series.stamp_ns, 1_000 * np.arange(len(frames)))
    np.testing.assert_array_equal(series.angular_velocity, np.column_stack([k, -k, 2 * k]))
    np.testing.assert_array_equal(series.linear_acceleration[:, 2], 9.8 + k)
    np.testing.assert_array_equal(series.orientation[:, 3], np.cos(k / 10))


def test_joint_names_changing_mid_topic_are_refused_with_the_message_index(
    tmp_path: Path,
) -> None:
    msgs = []
    for i in range(6):
        names = ("a", "b") if i < 4 else ("a", "c")
        msg = JointStateColumns(np.array([i]), names, np.array([[i, -i]], float),
                                np.array([[0.0, 1.0]])).message(0)  # fmt: skip
        msgs.append(("/js", reader.JOINT_STATE, i, bytes(serialize_message(msg))))
    bag = tmp_path / "js"
    _write(bag, msgs)
    with pytest.raises(BagError, match=r"bag .*js: /js message 4 \(js.mcap\): names \['a', 'c'\]"):
        with Bag(bag) as opened:
            opened.joint_states("/js")


def test_one_pass_read_of_several_topics_equals_reading_each(tmp_path: Path) -> None:
    bag = tmp_path / "two"
    msgs = []
    for i in range(40_000):  # more than one decoding chunk
        msgs.append(("/a", reader.IMU, 2 * i, _imu(2 * i, "a", i * 1e-3)))
        if i % 3 == 0:
            msgs.append(("/b", reader.IMU, 2 * i + 1, _imu(2 * i + 1, "bee", -i * 1e-3)))
    _write(bag, msgs)
    with Bag(bag) as opened:
        both = opened.imus(["/a", "/b"])
        alone_of = {topic: opened.imu(topic) for topic in ("/a", "/b")}
    for topic, n in (("/a", 40_000), ("/b", 13_334)):
        alone = alone_of[topic]
        assert both[topic].stamp_ns.size == n
        for field in ("stamp_ns", "orientation", "angular_velocity", "linear_acceleration"):
            np.testing.assert_array_equal(getattr(both[topic], field), getattr(alone, field))
    # and the values are the ones written, sample by sample
    k = np.arange(40_000) * 1e-3
    np.testing.assert_array_equal(both["/a"].angular_velocity[:, 0], k)


# --------------------------------------------------------------------------- property

IMU_SIZE = len(_imu(0, "seat_link", 0.0))


@pytest.fixture(scope="module")
def twelve(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Bag]:
    """A bag of 12 Imu messages on /imu (one file, b.mcap), for the rows' counts and names."""
    path = tmp_path_factory.mktemp("rows") / "b"
    _write(path, [("/imu", reader.IMU, i, _imu(i, "seat_link", 0.0)) for i in range(12)])
    with Bag(path) as bag:
        yield bag


@settings(deadline=None, derandomize=True, database=None, max_examples=60)
@given(
    flips=st.lists(
        st.tuples(st.integers(0, 11), st.integers(0, IMU_SIZE - 1), st.integers(0, 255)),
        max_size=4,
    ),
    resize=st.one_of(st.none(), st.tuples(st.integers(0, 11), st.integers(-40, 8))),
)
def test_decoding_spoilt_bytes_gives_rclpys_values_or_names_the_message(
    twelve: Bag, flips: list[tuple[int, int, int]], resize: tuple[int, int] | None
) -> None:
    """Bytes changed anywhere (values, padding, the frame id, its length, the CDR header)
    or cut or lengthened: the vectorised reader gives exactly what rclpy decodes from each
    message, or a BagError naming the first message rclpy cannot decode; nothing else."""
    raws = [bytearray(_imu(1_000 * i, "seat_link", 0.1 * i)) for i in range(12)]
    for i, at, value in flips:
        raws[i][at] = value
    if resize is not None:
        i, change = resize
        raws[i] = raws[i][: len(raws[i]) + change] if change < 0 else raws[i] + bytes(change)
    expected: list[Imu | None] = []
    for raw in raws:
        try:
            expected.append(deserialize_message(bytes(raw), Imu))
        except Exception:
            expected.append(None)
    rows = reader._TopicRows(twelve, "/imu", reader.IMU, None)
    bad = next((i for i, m in enumerate(expected) if m is None), None)
    try:
        for raw in raws:
            rows.add(bytes(raw))
        got = {name: rows.column(name) for name in ("stamp_ns", *reader.IMU_FIELDS)}
    except BagError as exc:
        assert bad is not None, exc
        where = f"bag {twelve.path}: /imu message {bad} (b.mcap)"
        assert f"{where}: cannot be decoded as sensor_msgs/msg/Imu" in str(exc)
        return
    assert bad is None, f"message {bad} does not decode, but the reader took it"
    ms = [m for m in expected if m is not None]
    np.testing.assert_array_equal(
        got["stamp_ns"], [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in ms]
    )
    np.testing.assert_array_equal(
        got["orientation"],
        [
            (m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w) for m in ms
        ],  # fmt: skip
    )
    for field in ("angular_velocity", "linear_acceleration"):
        want = [(getattr(m, field).x, getattr(m, field).y, getattr(m, field).z) for m in ms]
        np.testing.assert_array_equal(got[field], want)
