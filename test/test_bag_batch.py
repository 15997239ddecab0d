"""The batch path of ``vib-twin simulate``: a topic's CDR bytes built at once equal rosbags'
``serialize_cdr`` and rclpy's ``serialize_message``, and the bag the one writer makes of a run
in rows of records (``BagWriter.write_rows``, the MCAP back-end's fast path) equals the bag
of the same run written message by message in time order, for every reader the project uses."""

from __future__ import annotations

import contextlib
import io
import json
import struct
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import vib_twin
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vib_twin import cli
from vib_twin.bag.cdr import CdrLayout
from vib_twin.bag.encode import encode, encode_bytes, layout_of
from vib_twin.bag.errors import BagError
from vib_twin.bag.mcap_format import CHUNK_SIZE
from vib_twin.bag.metadata import qos_profile
from vib_twin.bag.reader import Bag
from vib_twin.bag.run_writer import write_run
from vib_twin.bag.writer import BagWriter, Storage
from vib_twin.errors import VibTwinError
from vib_twin.ros_interface import (
    ClockColumns,
    ImuColumns,
    JointStateColumns,
    MessageColumns,
    message_class,
)
from vib_twin.runs import Run, Segment, TopicBatch
from vib_twin.systems import get_system, load_values

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

TS = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000
# stamps at the edges of builtin_interfaces/Time (int32 s, floor division for negatives)
EXTREME_STAMPS = [0, 1, -1, NS - 1, -NS, (2**31 - 1) * NS + NS - 1, -(2**31) * NS]
# values whose bits must survive: signed zeros, the smallest subnormal, the largest, infinities
SPECIAL = [-0.0, 0.0, 5e-324, -5e-324, 1.7976931348623157e308, -1.7976931348623157e308]
SPECIAL += [float("inf"), float("-inf"), 1.0 / 3.0]
FRAMES = ["", "a", "ab", "abc", "abcd", "seat_link", "cab_link", "table_link", "ünï"]


def stamps(rng: np.random.Generator, n: int) -> np.ndarray:
    random = rng.integers(-(2**31) * NS, 2**31 * NS, n - len(EXTREME_STAMPS))
    return np.concatenate([np.array(EXTREME_STAMPS, dtype=np.int64), random])


def values(rng: np.random.Generator, n: int, width: int) -> np.ndarray:
    """Random normals with the special values sprinkled in (at random rows and columns)."""
    out = rng.normal(size=(n, width)) * 10.0 ** rng.integers(-300, 300, size=(n, width))
    if width:
        picks = rng.integers(0, n, size=3 * len(SPECIAL))
        for i, row in enumerate(picks):
            out[row, i % width] = SPECIAL[i % len(SPECIAL)]
    return out


# Independent references: the same message built as a rosbags message and serialized there.
def _rosbags_time(ns: int) -> Any:
    sec, nanosec = divmod(ns, NS)
    return TS.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _rosbags_header(ns: int, frame_id: str) -> Any:
    return TS.types["std_msgs/msg/Header"](stamp=_rosbags_time(ns), frame_id=frame_id)


def rosbags_cdr(columns: MessageColumns, k: int) -> bytes:
    ns = int(columns.stamp_ns[k])
    if isinstance(columns, ClockColumns):
        msg = TS.types["rosgraph_msgs/msg/Clock"](clock=_rosbags_time(ns))
    elif isinstance(columns, ImuColumns):
        quaternion = TS.types["geometry_msgs/msg/Quaternion"]
        vector = TS.types["geometry_msgs/msg/Vector3"]
        o, w, a = (
            columns.orientation_xyzw[k],
            columns.angular_velocity[k],
            columns.linear_acceleration[k],
        )
        var_o, var_w, var_a = columns.variances
        msg = TS.types["sensor_msgs/msg/Imu"](
            header=_rosbags_header(ns, columns.frame_id),
            orientation=quaternion(x=o[0], y=o[1], z=o[2], w=o[3]),
            orientation_covariance=np.diag([var_o] * 3).ravel(),
            angular_velocity=vector(x=w[0], y=w[1], z=w[2]),
            angular_velocity_covariance=np.diag([var_w] * 3).ravel(),
            linear_acceleration=vector(x=a[0], y=a[1], z=a[2]),
            linear_acceleration_covariance=np.diag([var_a] * 3).ravel(),
        )
    else:
        effort = columns.effort[k] if columns.effort is not None else np.zeros(0)
        msg = TS.types["sensor_msgs/msg/JointState"](
            header=_rosbags_header(ns, columns.frame_id),
            name=list(columns.names),
            position=np.array(columns.position[k], dtype=np.float64),
            velocity=np.array(columns.velocity[k], dtype=np.float64),
            effort=np.array(effort, dtype=np.float64),
        )
    return bytes(TS.serialize_cdr(msg, columns.msgtype))


def assert_rclpy_agrees(ours: bytes, theirs: bytes, layout: CdrLayout, what: str) -> None:
    """rclpy's bytes equal ours but where rmw_fastrtps leaves bytes unwritten: the padding
    (ours 0) and the tail its size estimate adds after an empty float64 sequence."""
    assert len(ours) == layout.size, what
    assert len(theirs) >= len(ours), what
    mine = np.frombuffer(ours, dtype=np.uint8)
    head = np.frombuffer(theirs[: len(ours)], dtype=np.uint8)
    data = ~layout.padding
    differing = np.flatnonzero(mine[data] != head[data])
    assert differing.size == 0, f"{what}: data bytes {np.flatnonzero(data)[differing]} differ"
    assert not mine[layout.padding].any(), f"{what}: padding not zero"


def check_batch(columns: MessageColumns) -> None:
    rows = encode(columns)
    layout = layout_of(columns)
    cls = message_class(columns.msgtype)
    for k in range(len(columns)):
        ours = rows[k].tobytes()
        what = f"{columns.msgtype} message {k}"
        assert ours == rosbags_cdr(columns, k), what
        message = columns.message(k)
        assert_rclpy_agrees(ours, serialize_message(message), layout, what)
        back = deserialize_message(ours, cls)  # rclpy reads ours as its own, bit for bit
        assert back == message, what
        assert_rclpy_agrees(ours, serialize_message(back), layout, f"{what}, read by rclpy")


@pytest.mark.parametrize("frame_id", FRAMES)
def test_imu_bytes_equal_rosbags_and_rclpy(frame_id: str) -> None:
    rng = np.random.default_rng(len(frame_id))
    n = 40
    check_batch(
        ImuColumns(
            stamps(rng, n),
            frame_id,
            values(rng, n, 4),
            values(rng, n, 3),
            values(rng, n, 3),
            (float(rng.random()), -0.0, 1e-300),
        )
    )


@pytest.mark.parametrize(
    "names",
    [(), ("a",), ("cab_z", "cab_roll", "cab_pitch", "seat_z"), ("mount_1",) * 4, ("ab", "abcde")],
)
@pytest.mark.parametrize("lengths", [(-1, -1, 0), (-1, -1, -1), (0, 0, 0), (1, 0, 2), (0, 3, 0)])
@pytest.mark.parametrize("frame_id", ["", "xy", "world"])
def test_joint_state_bytes_equal_rosbags_and_rclpy(
    names: tuple[str, ...], lengths: tuple[int, int, int], frame_id: str
) -> None:
    """-1: one value per joint. Empty sequences are where rclpy's buffer gets a tail."""
    rng = np.random.default_rng(len(names) * 7 + len(frame_id))
    n = 25
    n_pos, n_vel, n_eff = (len(names) if length < 0 else length for length in lengths)
    check_batch(
        JointStateColumns(
            stamps(rng, n),
            names,
            values(rng, n, n_pos),
            values(rng, n, n_vel),
            values(rng, n, n_eff) if n_eff else None,
            frame_id,
        )
    )


@pytest.mark.parametrize("frame_id", FRAMES)
def test_wrench_bytes_of_the_streamed_yaw_test_equal_rosbags_and_rclpy(frame_id: str) -> None:
    """The streamed yaw test's planar actuator commands (F_X, 0, F_Z, no moment)."""
    from geometry_msgs.msg import WrenchStamped

    from vib_twin.bag.cdr import wrench_stamped_layout
    from vib_twin.ros_interface import WrenchColumns, stamp

    rng = np.random.default_rng(len(frame_id) + 11)
    n = 30
    ns, force_xz = stamps(rng, n), values(rng, n, 2)
    force = np.zeros((n, 3))
    force[:, 0], force[:, 2] = force_xz[:, 0], force_xz[:, 1]
    raw = encode_bytes(WrenchColumns(ns, frame_id, force, np.zeros((n, 3))))
    layout = wrench_stamped_layout(frame_id)
    vector = TS.types["geometry_msgs/msg/Vector3"]
    for k in range(n):
        ours = raw[k].tobytes()
        what = f"WrenchStamped message {k}"
        msg = WrenchStamped()
        msg.header.stamp = stamp(int(ns[k]))
        msg.header.frame_id = frame_id
        msg.wrench.force.x, msg.wrench.force.z = float(force_xz[k, 0]), float(force_xz[k, 1])
        assert_rclpy_agrees(ours, serialize_message(msg), layout, what)
        assert deserialize_message(ours, WrenchStamped) == msg, what
        theirs = TS.types["geometry_msgs/msg/WrenchStamped"](
            header=_rosbags_header(int(ns[k]), frame_id),
            wrench=TS.types["geometry_msgs/msg/Wrench"](
                force=vector(x=force_xz[k, 0], y=0.0, z=force_xz[k, 1]),
                torque=vector(x=0.0, y=0.0, z=0.0),
            ),
        )
        assert ours == bytes(TS.serialize_cdr(theirs, "geometry_msgs/msg/WrenchStamped")), what


def test_clock_bytes_equal_rosbags_and_rclpy() -> None:
    columns = ClockColumns(stamps(np.random.default_rng(3), 60))
    rows = encode(columns)
    for k in range(len(columns)):
        ours = rows[k].tobytes()
        assert ours == rosbags_cdr(columns, k) == serialize_message(columns.message(k))


def test_stamps_beyond_int32_seconds_are_refused() -> None:
    for ns in (2**31 * NS, -(2**31) * NS - 1):
        with pytest.raises(BagError, match="int32 seconds"):
            encode(ClockColumns(np.array([0, ns], dtype=np.int64)), "/clock")


# --- bags: rows of records against message by message ---------------------------------------

CAB = ["cab_seat", "--scenario", "bumps_both_sides_4p4kmh"]
TABLE = ["isolation_table", "--scenario", "lcd_inspection_diagonal"]


def simulate(out: Path, *args: str, twin: list[str] = CAB) -> str:
    """``vib-twin simulate`` in this process; its standard output."""
    parsed = cli.build_parser().parse_args(["simulate", *twin, *args, "--out", str(out)])
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert parsed.func(parsed) == 0
    return printed.getvalue()


def per_message(
    out: Path,
    twin: list[str],
    duration: float,
    storage: Storage = Storage.MCAP,
    compress: bool = False,
    topics: list[str] | None = None,
) -> None:
    """The same run written one message at a time (``BagWriter.write``), in time order and
    in each segment's topic order at one stamp."""
    system = get_system(twin[0])
    values = load_values(system, None, {"scenario": twin[2], "duration": duration})
    run = system.run(values)
    specs = {spec.name: spec for spec in system.topics()}
    wanted = set(topics or specs)
    with BagWriter(out, storage, compress) as writer:
        for batch in [*run.leading, *(b for s in run.segments for b in s.batches)]:
            if batch.topic in wanted:
                spec = specs[batch.topic]
                writer.add_topic(spec.name, spec.msgtype, [qos_profile(spec.qos)])
        run = system.run(values)
        for batch in run.leading:
            if batch.topic in wanted:
                writer.write(batch.topic, int(batch.stamp_ns[0]), batch.datas()[0])
        for segment in run.segments:
            order = [b for b in segment.batches if b.topic in wanted]
            messages = sorted(
                (int(t), i, b.topic, data)
                for i, b in enumerate(order)
                for t, data in zip(b.stamp_ns, b.datas(), strict=True)
            )
            for stamp, _, topic, data in messages:
                writer.write(topic, stamp, data)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """2 s of the bump run (3 MCAP chunks), both ways; and compressed, with a topic subset."""
    root = tmp_path_factory.mktemp("batch")
    subset = ["/seat/imu", "/vib_twin/config", "/cab/mounts"]
    made = {"plain_batch": root / "plain_batch", "subset_batch": root / "subset_batch"}
    assert simulate(made["plain_batch"], "--duration", "2").startswith("wrote ")
    simulate(made["subset_batch"], "--duration", "1.2", "--compress", "--topics", *subset)
    made["plain_per_message"] = root / "plain_per_message"
    per_message(made["plain_per_message"], CAB, 2.0)
    made["subset_per_message"] = root / "subset_per_message"
    per_message(made["subset_per_message"], CAB, 1.2, compress=True, topics=subset)
    return made


def mcap_file(bag: Path) -> Path:
    (path,) = bag.glob("*.mcap")
    return path


def records(bag: Path, log_time_order: bool = True) -> list[tuple[Any, ...]]:
    with mcap_file(bag).open("rb") as f:
        return [
            (
                ch.topic,
                ch.message_encoding,
                sch.name,
                m.log_time,
                m.publish_time,
                m.sequence,
                m.data,
            )
            for sch, ch, m in make_reader(f).iter_messages(log_time_order=log_time_order)
        ]


LATCHED = ("/vib_twin/config", "/xy_stage/trajectory")  # serialized by rclpy


def assert_same_bags(batch: Path, per_message: Path) -> None:
    for in_time_order in (True, False):
        ours, theirs = records(batch, in_time_order), records(per_message, in_time_order)
        assert [r[:6] for r in ours] == [r[:6] for r in theirs]  # topic ... sequence
        for k, (mine, old) in enumerate(zip(ours, theirs, strict=True)):
            if mine[6] == old[6]:
                continue
            # Only a message rclpy serialized on both paths (the configuration, the
            # trajectory) may differ: rclpy leaves CDR's alignment padding uninitialised (a
            # JointTrajectory's Duration after its names holds whatever the buffer held), so
            # the length and every field must be equal.
            topic, msgtype = mine[0], mine[2]
            assert topic in LATCHED and len(mine[6]) == len(old[6]), f"{topic} message {k}"
            cls = message_class(msgtype)
            assert deserialize_message(mine[6], cls) == deserialize_message(old[6], cls), (
                f"{topic} message {k}"
            )
    meta = [
        yaml.safe_load((b / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        for b in (batch, per_message)
    ]
    for m, b in zip(meta, (batch, per_message), strict=True):
        assert m["relative_file_paths"] == [f"{b.name}.mcap"]
        m["relative_file_paths"] = m["files"][0]["path"] = "-"
    assert meta[0] == meta[1]
    summaries = []
    for b in (batch, per_message):
        with mcap_file(b).open("rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None and summary.statistics is not None
        summaries.append(summary)
    ours_s, old_s = summaries
    # the chunk count may differ: message by message a chunk closes mid-row
    stats = [dict(vars(s.statistics)) for s in (ours_s, old_s) if s.statistics is not None]
    for s in stats:
        s.pop("chunk_count")
    assert stats[0] == stats[1]
    assert [(c.id, c.topic, c.message_encoding, c.metadata) for c in ours_s.channels.values()] == [
        (c.id, c.topic, c.message_encoding, c.metadata) for c in old_s.channels.values()
    ]
    assert {(s.id, s.name, s.encoding, s.data) for s in ours_s.schemas.values()} == {
        (s.id, s.name, s.encoding, s.data) for s in old_s.schemas.values()
    }


def test_batch_bag_equals_the_per_message_bag(bags: dict[str, Path]) -> None:
    assert_same_bags(bags["plain_batch"], bags["plain_per_message"])


def test_compressed_topic_subset_equals_the_per_message_bag(bags: dict[str, Path]) -> None:
    assert_same_bags(bags["subset_batch"], bags["subset_per_message"])
    with mcap_file(bags["subset_batch"]).open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert {c.topic for c in summary.channels.values()} == {
        "/seat/imu",
        "/vib_twin/config",
        "/cab/mounts",
    }


def test_offered_qos_profiles_are_rosbag2_jazzys(bags: dict[str, Path]) -> None:
    """Latched topics transient-local, the sensor streams as the nodes publish them; the
    MCAP channel carries the same list as YAML text, as rosbag2 writes it."""
    info = yaml.safe_load((bags["plain_batch"] / "metadata.yaml").read_text())
    topics = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]
    }
    infinite = {"sec": 9223372036, "nsec": 854775807}
    assert topics["/vib_twin/config"] == [
        {
            "history": "keep_last",
            "depth": 1,
            "reliability": "reliable",
            "durability": "transient_local",
            "deadline": infinite,
            "lifespan": infinite,
            "liveliness": "automatic",
            "liveliness_lease_duration": infinite,
            "avoid_ros_namespace_conventions": False,
        }
    ]
    for topic in ("/clock", "/seat/imu", "/cab/mounts"):
        (profile,) = topics[topic]
        assert (profile["durability"], profile["reliability"], profile["depth"]) == (
            "volatile",
            "reliable",
            1000,
        )
    with mcap_file(bags["plain_batch"]).open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for channel in summary.channels.values():
        text = channel.metadata["offered_qos_profiles"]
        assert yaml.safe_load(text) == topics[channel.topic]


def _chunks_and_indexes(path: Path) -> Iterator[tuple[Chunk, list[MessageIndex]]]:
    chunk: Chunk | None = None
    indexes: list[MessageIndex] = []
    with path.open("rb") as f:
        for record in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                if chunk is not None:
                    yield chunk, indexes
                chunk, indexes = record, []
            elif isinstance(record, MessageIndex):
                indexes.append(record)
    assert chunk is not None
    yield chunk, indexes


@pytest.mark.parametrize("name", ["plain_batch", "subset_batch"])
def test_chunks_are_about_a_mebibyte_and_every_message_index_points_at_its_message(
    bags: dict[str, Path], name: str
) -> None:
    path = mcap_file(bags[name])
    chunks = list(_chunks_and_indexes(path))
    if name == "plain_batch":
        assert len(chunks) == 3
    indexed = 0
    for chunk, indexes in chunks:
        data = zstd.decompress(chunk.data) if chunk.compression == "zstd" else chunk.data
        assert len(data) == chunk.uncompressed_size
        assert chunk.uncompressed_size < CHUNK_SIZE + 2000  # closed after the row that fills it
        times = []
        for index in indexes:
            for log_time, offset in index.records:
                opcode, _, channel_id, _, at = struct.unpack_from("<BQHIQ", data, offset)
                assert (opcode, channel_id, at) == (0x05, index.channel_id, log_time)
                times.append(log_time)
                indexed += 1
        assert (min(times), max(times)) == (chunk.message_start_time, chunk.message_end_time)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None and summary.statistics is not None
        assert indexed == summary.statistics.message_count
        for chunk_index in summary.chunk_indexes:
            for channel_id, offset in chunk_index.message_index_offsets.items():
                f.seek(offset)
                opcode, _, found = struct.unpack("<BQH", f.read(11))
                assert (opcode, found) == (0x07, channel_id)


def test_every_reader_reads_the_batch_bag_as_the_per_message_one(bags: dict[str, Path]) -> None:
    batch, old = bags["plain_batch"], bags["plain_per_message"]
    with AnyReader([batch], default_typestore=TS) as any_reader:  # rosbags: all deserialize
        count = 0
        for connection, _, raw in any_reader.messages():
            any_reader.deserialize(raw, connection.msgtype)
            count += 1
    assert count == len(records(old))
    decoded = []
    for bag in (batch, old):
        with mcap_file(bag).open("rb") as f:
            decoded.append(
                [
                    (ch.topic, m.log_time, str(msg))
                    for _, ch, m, msg in make_reader(
                        f, decoder_factories=[DecoderFactory()]
                    ).iter_decoded_messages()
                ]
            )
    assert decoded[0] == decoded[1]  # mcap-ros2-support
    with Bag(batch) as batch_bag, Bag(old) as old_bag:
        for topic in ("/seat/imu", "/cab/imu"):
            a, b = batch_bag.imu(topic), old_bag.imu(topic)
            for field in ("stamp_ns", "orientation", "angular_velocity", "linear_acceleration"):
                np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        for topic in ("/cab/joint_states", "/cab/mounts"):
            c, d = batch_bag.joint_states(topic), old_bag.joint_states(topic)
            assert c.names == d.names
            for field in ("stamp_ns", "position", "velocity", "effort"):
                np.testing.assert_array_equal(getattr(c, field), getattr(d, field))
    infos = []
    for bag in (batch, old):
        info = json.loads(vib_twin("bag", "info", str(bag), "--json").stdout)
        info.pop("bag"), info.pop("files"), info.pop("size_bytes")
        infos.append(info)
    assert infos[0] == infos[1]
    analyses = []
    for bag in (batch, old):
        analysis = json.loads(vib_twin("analyze", str(bag), "--json").stdout)
        assert analysis.pop("bag") == str(bag)
        analyses.append(analysis)
    assert analyses[0] == analyses[1]


def test_isolation_table_batch_bag_equals_the_per_message_bag(tmp_path: Path) -> None:
    """The table's run: two leading messages (config, trajectory) and the stage topic."""
    simulate(tmp_path / "batch", "--duration", "1.5", twin=TABLE)
    per_message(tmp_path / "per_message", TABLE, 1.5)
    assert_same_bags(tmp_path / "batch", tmp_path / "per_message")
    topics = {r[0] for r in records(tmp_path / "batch")}
    assert {"/xy_stage/trajectory", "/xy_stage/joint_states", "/table/imu"} <= topics


def test_sqlite3_bag_holds_the_messages_of_the_mcap_one(tmp_path: Path) -> None:
    simulate(tmp_path / "sqlite3", "--duration", "0.2", "--storage", "sqlite3")
    simulate(tmp_path / "mcap", "--duration", "0.2")
    got = []
    for way in ("sqlite3", "mcap"):
        with AnyReader([tmp_path / way], default_typestore=TS) as r:
            got.append(sorted((c.topic, t, bytes(raw)) for c, t, raw in r.messages()))
    assert got[0] == got[1]
    metas = [
        yaml.safe_load((tmp_path / way / "metadata.yaml").read_text())
        for way in ("sqlite3", "mcap")
    ]
    assert [m["rosbag2_bagfile_information"]["topics_with_message_count"] for m in metas][
        0
    ] == metas[1]["rosbag2_bagfile_information"]["topics_with_message_count"]


def test_only_the_configuration_topic(tmp_path: Path) -> None:
    printed = simulate(tmp_path / "b", "--duration", "0.1", "--topics", "/vib_twin/config")
    assert printed.endswith("(1 messages)\n")
    per_message(tmp_path / "m", CAB, 0.1, topics=["/vib_twin/config"])
    assert_same_bags(tmp_path / "b", tmp_path / "m")


def _clock_run(stamps: list[int]) -> Run:
    ns = np.array(stamps, dtype=np.int64)
    batch = TopicBatch("/clock", ns, encode_bytes(ClockColumns(np.maximum(ns, 0))))
    return Run((), iter([Segment((batch,), len(ns))]))


def test_existing_bag_and_bad_input_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "b"
    simulate(out, "--duration", "0.05")
    with pytest.raises(BagError, match="already exists"):
        simulate(out, "--duration", "0.05")
    with pytest.raises(VibTwinError, match="not published by cab_seat"):
        simulate(tmp_path / "c", "--duration", "0.05", "--topics", "/nope")
    assert not (tmp_path / "c").exists()
    clock = {"/clock": "rosgraph_msgs/msg/Clock"}
    with pytest.raises(BagError, match="cannot be negative"):
        write_run(tmp_path / "d", _clock_run([-1, 0]), clock, clock)
    with pytest.raises(BagError, match="go backwards"):
        write_run(tmp_path / "e", _clock_run([2, 1]), clock, clock)
    with pytest.raises(BagError, match="unknown to the ROS 2 Jazzy typestore"):
        write_run(tmp_path / "f", _clock_run([0]), {"/clock": "no_msgs/msg/Nope"}, clock)
    for name in "def":
        assert not (tmp_path / name).exists()  # refused before anything is created
    assert write_run(tmp_path / "g", _clock_run([0]), clock, clock, Storage.MCAP) == 1
