"""Bad bags: `vib-twin analyze`, `bag info` and `export` say what is wrong and lose nothing.

Each case is a bag as users get them (cut short by a killed writer, metadata.yaml missing or
stale, a topic of a type this ROS installation lacks, a message whose bytes do not decode, a
damaged chunk) and the test checks what the user sees: exit status 2 and one line naming the
bag, and where it applies the file, topic and message index, and what to do. Where
`vib-twin bag reindex` is the advice, the test takes it and checks the analysis then equals
the intact bag's (or, for a file cut short, that the messages recovered are exactly the
recorded ones up to the cut). The commands run in this process (``conftest.vib_twin``, the
entry point itself): a subprocess per command would cost ~2 s of imports each.
"""

from __future__ import annotations

import math
import shutil
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import vib_twin
from mcap.reader import make_reader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg

from vib_twin.analysis import cab_seat
from vib_twin.bag.cdr import imu_layout
from vib_twin.bag.errors import BagError
from vib_twin.bag.reader import Bag, ImuSeries
from vib_twin.bag.writer import BagWriter, typestore

BAD = 734  # the index of the message a case spoils (of 1001 per topic)
Message = tuple[str, str, int, bytes]  # topic, type, bag time ns, CDR bytes


def run(*argv: str) -> tuple[int, str]:
    """Exit status and stderr of ``vib-twin ARGV`` (in this process)."""
    result = vib_twin(*argv, check=False)
    return result.returncode, result.stderr


def refused(argv: list[str], *fragments: str) -> str:
    code, err = run(*argv)
    assert code == 2, err
    assert err.startswith("vib-twin: error: ") and err.count("\n") == 1, err
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"
    return err


def analysis(bag: Path) -> dict[str, Any]:
    with Bag(bag) as opened:
        doc = cab_seat.analyze_bag(opened)
    doc.pop("bag")
    return doc


def seat_imu(bag: Path) -> ImuSeries:
    with Bag(bag) as opened:
        return opened.imu("/seat/imu")


def write(bag: Path, messages: list[Message], **options: Any) -> Path:
    with BagWriter(bag, **options) as writer:
        for topic, msgtype, ns, data in messages:
            writer.add_topic(topic, msgtype)
            writer.write(topic, ns, data)
    return bag


def spoil(messages: list[Message], topic: str, edit: Any) -> list[Message]:
    """The messages with message BAD of ``topic`` replaced by ``edit(bytes)``."""
    out, seen = [], 0
    for m in messages:
        if m[0] == topic:
            if seen == BAD:
                m = (m[0], m[1], m[2], edit(m[3]))
            seen += 1
        out.append(m)
    return out


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("bad_bags") / "good"
    vib_twin("simulate", "cab_seat", "--scenario", "bumps_both_sides_4p4kmh",
             "--duration", "1.0", "--out", str(bag))  # fmt: skip
    return bag


@pytest.fixture(scope="module")
def recorded(good: Path) -> list[Message]:
    with Bag(good) as bag:
        return [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in bag.raw()]


@pytest.fixture(scope="module")
def intact(good: Path) -> dict[str, Any]:
    return analysis(good)


def test_a_missing_path_an_empty_directory_and_a_stray_file_are_not_bags(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    stray = tmp_path / "notes.txt"
    stray.write_text("not a bag\n")
    for bag, what in ((tmp_path / "nowhere", "does not exist"), (empty, "is not a bag"),
                      (stray, "is a file, not a bag")):  # fmt: skip
        for argv in (["analyze", str(bag)], ["export", str(bag), "--out", str(tmp_path / "x")]):
            refused(argv, f"bag {bag} ", what)
        refused(["bag", "info", str(bag)], str(bag))
    assert not (tmp_path / "x").exists()


def test_a_file_cut_short_is_named_and_reindex_recovers_the_recorded_messages(
    good: Path, tmp_path: Path
) -> None:
    bag = tmp_path / "cut"
    shutil.copytree(good, bag)
    (file,) = bag.glob("*.mcap")
    data = file.read_bytes()
    file.write_bytes(data[: len(data) * 2 // 3])  # a killed writer: no summary, no footer
    hint = f"`vib-twin bag reindex {bag}`"
    for argv in (["analyze", str(bag)], ["bag", "info", str(bag)],
                 ["export", str(bag), "--out", str(tmp_path / "x")]):  # fmt: skip
        refused(argv, f"bag {bag}: {file.name} is cut short", hint)
    assert run("bag", "reindex", str(bag))[0] == 0
    got, want = seat_imu(bag), seat_imu(good)
    n = got.stamp_ns.size
    assert 300 < n < 1001  # the complete chunks before the cut, message for message
    np.testing.assert_array_equal(got.stamp_ns, want.stamp_ns[:n])
    np.testing.assert_array_equal(got.linear_acceleration, want.linear_acceleration[:n])
    # what is left is shorter than the 1 s ISO 2631-1 needs: the analysis says so
    refused(["analyze", str(bag)], f"bag {bag}: /seat/imu vertical, ISO 2631-1: "
            f"acceleration has {n} samples", "need at least 1000 samples")  # fmt: skip


def _drop_metadata(bag: Path) -> None:
    (bag / "metadata.yaml").unlink()


def _list_a_missing_file(bag: Path) -> None:
    _edit_metadata(bag, lambda info: info["relative_file_paths"].append("good_9.mcap"))


def _miscount(bag: Path) -> None:
    def edit(info: dict[str, Any]) -> None:
        for t in info["topics_with_message_count"]:
            if t["topic_metadata"]["name"] == "/seat/imu":
                t["message_count"] = 700  # as a recorder killed mid-run left it

    _edit_metadata(bag, edit)


def _forget_a_topic(bag: Path) -> None:
    def edit(info: dict[str, Any]) -> None:
        topics = info["topics_with_message_count"]
        info["topics_with_message_count"] = [
            t for t in topics if t["topic_metadata"]["name"] != "/seat/imu"
        ]

    _edit_metadata(bag, edit)


def _forget_a_file(bag: Path) -> None:
    (file,) = bag.glob("*.mcap")
    shutil.copy(file, bag / "good_1.mcap")  # a later split file the metadata never got


def _break_yaml(bag: Path) -> None:
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [version: 9\n")


def _edit_metadata(bag: Path, edit: Any) -> None:
    path = bag / "metadata.yaml"
    doc = yaml.safe_load(path.read_text())
    edit(doc["rosbag2_bagfile_information"])
    path.write_text(yaml.safe_dump(doc))


@pytest.mark.parametrize(
    ("damage", "fragments"),
    [
        (_drop_metadata, ["has no metadata.yaml", "rebuild it from good.mcap"]),
        (_list_a_missing_file, ["metadata.yaml lists good_9.mcap, which does not exist"]),
        (_miscount, ["metadata.yaml is stale: it counts 700 /seat/imu messages", "hold 1001"]),
        (_forget_a_topic, ["metadata.yaml is stale: it does not list /seat/imu"]),
        (_forget_a_file, ["metadata.yaml is stale: it does not list good_1.mcap"]),
        (_break_yaml, ["metadata.yaml cannot be read (", "at line 2, column 1)"]),
    ],
)
def test_missing_or_stale_metadata_is_refused_and_reindex_restores_the_analysis(
    good: Path,
    intact: dict[str, Any],
    tmp_path: Path,
    damage: Any,
    fragments: list[str],
) -> None:
    bag = tmp_path / "b"
    shutil.copytree(good, bag)
    damage(bag)
    hint = f"`vib-twin bag reindex {bag}`"
    refused(["analyze", str(bag)], f"bag {bag}", hint, *fragments)
    refused(["bag", "info", str(bag)], hint, *fragments)  # the same checks, one line
    if damage is _miscount:  # export checks a bag the same way
        refused(["export", str(bag), "--out", str(tmp_path / "x")], hint, *fragments)
    (bag / "good_1.mcap").unlink(missing_ok=True)  # (the duplicate would count twice)
    assert run("bag", "reindex", str(bag))[0] == 0
    assert analysis(bag) == intact


def test_a_topic_of_a_type_this_ros_lacks_is_skipped_by_the_analysis(
    recorded: list[Message], intact: dict[str, Any], tmp_path: Path,
) -> None:  # fmt: skip
    store = typestore()
    store.register(get_types_from_msg("float64 pressure\nstring label\n", "acme_msgs/msg/Gauge"))
    gauge = store.types["acme_msgs/msg/Gauge"]
    bag = tmp_path / "acme"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns: dict[str, Any] = {}
        for topic, msgtype, ns, data in recorded:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], ns, data)
            if topic == "/clock":  # a foreign sensor interleaved with the twin's topics
                if "/acme/gauge" not in conns:
                    conns["/acme/gauge"] = w.add_connection(
                        "/acme/gauge", "acme_msgs/msg/Gauge", typestore=store
                    )
                raw = store.serialize_cdr(gauge(pressure=ns * 1e-9, label="g"), gauge.__msgtype__)
                w.write(conns["/acme/gauge"], ns, raw)
    assert analysis(bag) == intact
    with Bag(bag) as opened:
        assert opened.topics["/acme/gauge"] == ("acme_msgs/msg/Gauge", 1001)
    out = tmp_path / "tables"
    unknown = f"bag {bag}: /acme/gauge is acme_msgs/msg/Gauge, a message type not available"
    refused(["export", str(bag), "--out", str(out)], unknown)
    assert not out.exists()  # refused before any table was written
    alone = ["export", str(bag), "--out", str(out), "--topics", "/acme/gauge"]
    refused(alone, "nothing written: no topic asked for can be exported here")
    assert not out.exists()
    assert run("export", str(bag), "--out", str(out), "--topics", "/seat/imu")[0] == 0
    assert len((out / "seat__imu.csv").read_text().splitlines()) == 1 + 1001


def test_a_foreign_topic_of_a_known_type_is_left_alone(
    good: Path, recorded: list[Message], intact: dict[str, Any], tmp_path: Path
) -> None:
    store = typestore()
    temperature = store.types["sensor_msgs/msg/Temperature"]
    header = store.types["std_msgs/msg/Header"]
    stamp = store.types["builtin_interfaces/msg/Time"]
    extra = [
        ("/cab/temperature", "sensor_msgs/msg/Temperature", ns, bytes(store.serialize_cdr(
            temperature(header(stamp(0, ns), "cab"), 20.0 + 1e-9 * ns, 0.1),
            "sensor_msgs/msg/Temperature")))
        for ns in range(0, 1_000_000_001, 10_000_000)
    ]  # fmt: skip
    bag = write(tmp_path / "foreign", sorted(recorded + extra, key=lambda m: m[2]))
    assert analysis(bag) == intact


@pytest.mark.parametrize(
    ("edit", "split"),
    [
        (lambda b: b[:50], False),  # cut inside the orientation
        (lambda b: b[:12] + b"\xff\xff\xff\x7f" + b[16:], False),  # a 2 GB frame_id length
        (lambda b: b[:50], True),  # in the second file of a split bag
    ],
)
def test_a_message_that_does_not_decode_is_named_with_its_file_and_index(
    recorded: list[Message], tmp_path: Path,
    edit: Any, split: bool,
) -> None:  # fmt: skip
    options = {"max_duration_ns": 500_000_000} if split else {}
    bag = write(tmp_path / "spoilt", spoil(recorded, "/seat/imu", edit), **options)
    file = "spoilt_1.mcap" if split else "spoilt.mcap"
    where = f"bag {bag}: /seat/imu message {BAD} ({file}): cannot be decoded as sensor_msgs/msg/Imu"
    refused(["analyze", str(bag)], where)
    if not split:
        return
    export = ["export", str(bag), "--out", str(tmp_path / "x"), "--topics", "/seat/imu"]
    refused(export, where)
    assert run("bag", "info", str(bag))[0] == 0  # it only counts the messages


@pytest.mark.parametrize("value", [math.nan, -math.inf, 1e300, -2.0e6])
def test_a_non_finite_sample_is_named_and_never_analysed(
    recorded: list[Message], tmp_path: Path, value: float
) -> None:
    """NaN, inf and a finite value past what any accelerometer reports (1e6 m/s^2): the
    reader refuses the sample by message, field and value, for a pass over a topic's
    columns and for one message decoded alone (export reads those)."""

    def spoilt_z(data: bytes) -> bytes:
        offset = imu_layout("seat_link").dtype.fields["linear_acceleration"][1] + 16
        return data[:offset] + struct.pack("<d", value) + data[offset + 8 :]

    bag = write(tmp_path / "bad", spoil(recorded, "/seat/imu", spoilt_z))
    where = f"bag {bag}: /seat/imu message {BAD} (bad.mcap)"
    line = (
        f"{where}: linear_acceleration.z is {value!r}, not a measured value (valid: finite, "
        "within ±1e+06 m/s^2"
    )
    with Bag(bag) as opened:
        with pytest.raises(BagError) as columns:
            opened.imu("/seat/imu")
        with pytest.raises(BagError) as one_by_one:
            list(opened.messages("/seat/imu"))
        assert opened.imu("/cab/imu").linear_acceleration.shape == (1001, 3)  # the others read
    assert str(columns.value).startswith(line) and str(one_by_one.value) == str(columns.value)
    refused(["analyze", str(bag)], line)
    refused(["export", str(bag), "--out", str(tmp_path / "x"), "--topics", "/seat/imu"], line)
    assert not (tmp_path / "x" / "seat__imu.csv").exists()


def test_a_twin_topic_of_another_type_is_refused(recorded: list[Message], tmp_path: Path) -> None:
    store = typestore()
    text = bytes(
        store.serialize_cdr(store.types["std_msgs/msg/String"]("x"), "std_msgs/msg/String")
    )
    messages = [m if m[0] != "/seat/imu" else ("/seat/imu", "std_msgs/msg/String", m[2], text)
                for m in recorded]  # fmt: skip
    bag = write(tmp_path / "typed", messages)
    refused(["analyze", str(bag)],
            f"bag {bag}: /seat/imu is std_msgs/msg/String; a cab-seat bag records it as "
            "sensor_msgs/msg/Imu")  # fmt: skip


def test_a_damaged_chunk_is_named_with_the_file_and_the_last_message_read(
    recorded: list[Message], tmp_path: Path
) -> None:
    bag = write(tmp_path / "zstd", recorded, compress=True)
    (file,) = bag.glob("*.mcap")
    with file.open("rb") as f:
        chunks = sorted(
            make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    assert len(chunks) >= 2 and chunks[1].compression == "zstd"
    # the second chunk's zstd frame magic: opcode, length, 3 times, crc, "zstd", records size
    at = chunks[1].chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + 4 + 8
    data = bytearray(file.read_bytes())
    assert data[at : at + 4] == b"\x28\xb5\x2f\xfd"
    data[at : at + 4] = bytes(4)
    file.write_bytes(bytes(data))
    for argv in (["analyze", str(bag)], ["bag", "info", str(bag)],
                 ["export", str(bag), "--out", str(tmp_path / "x")]):  # fmt: skip
        refused(
            argv,
            f"bag {bag}: zstd.mcap: chunk at offset {chunks[1].chunk_start_offset} "
            "does not decompress (",
            f"`vib-twin bag reindex {bag}` keeps every other chunk",
        )
