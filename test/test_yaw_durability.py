"""The streamed yaw test (issue 7, long runs): segments carry the closed loop's state
exactly, the messages are the live run's, and ``--max-duration`` splits the bag into files
of the right spans that together hold every message once. (Memory and step rate over an
hour are measured by ``vib-twin bench --durability``, not here.)"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message

from vib_twin.bag import metadata
from vib_twin.bag.run_writer import write_run
from vib_twin.bag.writer import typestore
from vib_twin.bench.durability import check_bag, expected_files
from vib_twin.bench.mcap_scan import FileScan, ScanError
from vib_twin.cli import build_parser, main
from vib_twin.errors import VibTwinError
from vib_twin.ros_interface import message_class
from vib_twin.runs import Run, Segment
from vib_twin.systems import get_system, load_values

DURATION = 0.05  # s: 501 control periods, 51 of each 1 kHz topic
SPLIT = 0.02  # s of bag time per file
Messages = dict[str, list[tuple[int, bytes]]]


def _values(duration: float = DURATION) -> dict[str, object]:
    system = get_system("reflexion_joint")
    return dict(load_values(system, None, {"scenario": "yaw_test", "duration": duration}))


def _types() -> dict[str, str]:
    return {s.name: s.msgtype for s in get_system("reflexion_joint").topics()}


def _stream(segment_s: float, seen: list[int] | None = None) -> Run:
    stream = get_system("reflexion_joint").run(_values(), segment_s)

    def counted(segments: Iterator[Segment]) -> Iterator[Segment]:
        for segment in segments:
            if seen is not None:
                seen.append(segment.steps)
            yield segment

    return Run(stream.leading, counted(stream.segments))


def file_messages(path: Path) -> Messages:
    """(log time, CDR) per topic in file order."""
    out: Messages = defaultdict(list)
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, message.data))
    return out


def bag_messages(bag: Path) -> Messages:
    """Every file of the bag in metadata order, concatenated per topic."""
    out: Messages = defaultdict(list)
    for name in metadata.read(bag)["relative_file_paths"]:
        for topic, items in file_messages(bag / name).items():
            out[topic] += items
    return out


@pytest.fixture(scope="module")
def one_piece(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("yaw") / "one_piece"
    seen: list[int] = []
    write_run(bag, _stream(1.0, seen), _types(), set(_types()))
    assert seen == [501]  # one segment: every control period of the run
    return bag


def test_segmented_run_is_the_one_piece_run_bit_for_bit(one_piece: Path, tmp_path: Path) -> None:
    # 123 control periods per segment: cuts between reference samples and output samples
    seen: list[int] = []
    bag = tmp_path / "segmented"
    count = write_run(bag, _stream(0.0123, seen), _types(), set(_types()))
    assert seen == [123, 123, 123, 123, 9]
    whole, cut = bag_messages(one_piece), bag_messages(bag)
    assert count == sum(len(m) for m in whole.values()) == 3 * 501 + 3 * 51 + 1
    assert cut.keys() == whole.keys()
    for topic in whole:
        assert cut[topic] == whole[topic], topic  # stamps and bytes, message for message


def test_streamed_messages_are_canonical_cdr(one_piece: Path) -> None:
    """Each payload reads in rclpy (what the live nodes take) and is exactly rosbags' CDR
    of the message it decodes to. (The live lockstep bag against the offline one:
    test_live_yaw_test.)"""
    got = bag_messages(one_piece)
    store = typestore()
    for topic, msgtype in _types().items():
        cls = message_class(msgtype)
        for _, raw in got[topic]:
            deserialize_message(raw, cls)
            if topic != "/vib_twin/config":  # that one is rclpy's own bytes, as before
                again = store.serialize_cdr(store.deserialize_cdr(raw, msgtype), msgtype)
                assert bytes(again) == raw, topic
    wrench = message_class("geometry_msgs/msg/WrenchStamped")
    forces = [deserialize_message(raw, wrench).wrench for _, raw in got["/rig/actuator_wrench"]]
    assert any(w.force.x != 0.0 for w in forces) and any(w.force.z != 0.0 for w in forces)
    assert all(w.force.y == w.torque.x == w.torque.y == w.torque.z == 0.0 for w in forces)


def test_max_duration_splits_into_files_of_the_split_span(one_piece: Path, tmp_path: Path) -> None:
    # the writer's split (vib-twin simulate refuses splits under a second: a short run here)
    bag = tmp_path / "split"
    run = get_system("reflexion_joint").run(_values())
    write_run(bag, run, _types(), set(_types()), max_duration_ns=round(SPLIT * 1e9))
    names = metadata.read(bag)["relative_file_paths"]
    assert names == ["split_0.mcap", "split_1.mcap", "split_2.mcap"]
    spans = [(0, 20_000_000), (20_000_000, 40_000_000), (40_000_000, 50_000_001)]
    for name, (lo, hi) in zip(names, spans, strict=True):
        per_file = file_messages(bag / name)
        # every topic up to the same instant: the split is one instant for all of them
        assert set(per_file) >= {"/clock", "/rig/joint_states", "/yaw_test/reference"}
        for topic, items in per_file.items():
            stamps = [t for t, _ in items]
            assert lo <= min(stamps) and max(stamps) < hi, (name, topic)
            if topic != "/vib_twin/config":
                assert min(stamps) == lo, (name, topic)
    whole = bag_messages(one_piece)
    assert bag_messages(bag) == whole  # all of it, once, in order
    topics = metadata.read(bag)["topics_with_message_count"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in topics}
    assert counts == {topic: len(items) for topic, items in whole.items()}
    assert counts["/clock"] == 501 and counts["/rig/joint_states"] == 51
    assert len(names) == expected_files(50_000_000, 100_000, 20_000_000)
    # the durability benchmark's read-back agrees, and catches a damaged record
    periods = {"/vib_twin/config": 0, "/clock": 100_000, "/rig/actuator_state": 100_000,
               "/rig/actuator_wrench": 100_000, "/rig/joint_states": 1_000_000,
               "/rig/constraint_efforts": 1_000_000, "/yaw_test/reference": 1_000_000}  # fmt: skip
    check = check_bag(bag, periods)
    assert check.counts == counts and set(check.irregular.values()) == {0}
    assert check.files == 3 and check.longest_file_s < SPLIT
    damaged = bag / names[1]
    data = bytearray(damaged.read_bytes())
    data[data.index(b"\x05", len(data) // 3)] = 0x09  # a message record's opcode, uncompressed
    damaged.write_bytes(bytes(data))
    with pytest.raises(ScanError, match="no indexed message record|runs over"):
        list(FileScan(damaged).chunks())


def test_batch_twin_splits_with_the_same_messages(tmp_path: Path) -> None:
    whole, split = tmp_path / "cab", tmp_path / "cab_split"
    for bag, extra in ((whole, []), (split, ["--max-duration", "1"])):
        args = build_parser().parse_args(
            ["simulate", "cab_seat", "--scenario", "bumps_both_sides_4p4kmh", "--duration",
             "3.2", "--out", str(bag), *extra]
        )  # fmt: skip
        assert args.func(args) == 0
    assert metadata.read(split)["relative_file_paths"] == [f"cab_split_{i}.mcap" for i in range(4)]
    assert bag_messages(split) == bag_messages(whole)


@pytest.mark.parametrize("value", ["0", "-5", "nan", "0.0001", "0.999"])
def test_bad_max_duration_is_refused_before_any_bag(
    value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "reflexion_joint", "--scenario", "yaw_test", "--duration", "0.01",
              "--max-duration", value, "--out", str(out)])  # fmt: skip
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--max-duration {float(value)!r}" in err[0] and "seconds" in err[0]
    assert not out.exists()


def test_durability_benchmark_smallest_run_reads_its_bag_back(tmp_path: Path) -> None:
    """``bench --durability`` on its shortest run (3 s, a file per second): the bag's
    figures are computed from what was read back (timing and memory are not asserted)."""
    from vib_twin.bench.durability import durability_run

    bag = tmp_path / "durability"
    figures = {f.name: f for f in durability_run(3 / 3600, 1.0, bag)}
    assert figures["durability_bag_message_errors"].value == 0.0
    assert figures["durability_bag_file_count_error"].value == 0.0
    assert figures["durability_bag_longest_file_s"].value == pytest.approx(1.0 - 1e-4)
    assert len(metadata.read(bag)["relative_file_paths"]) == 4  # [0, 1), [1, 2), [2, 3), 3
    assert "30,000 control periods" in figures["durability_steps_per_s"].note
    with pytest.raises(VibTwinError, match="exists already"):
        durability_run(3 / 3600, 1.0, bag)
