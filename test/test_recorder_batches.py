"""The recorder's batch path: ``BagWriter.write_pass`` (batch by batch or whole passes)
against ``write`` message by message, and the recorder's bounded write cache (``BatchCache``)."""

from __future__ import annotations

import random
import threading
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from vib_twin.bag.cache import BatchCache, CacheStats
from vib_twin.bag.writer import BagWriter, Storage
from vib_twin.ros_interface import stamp

TYPES = {
    "/seat/imu": "sensor_msgs/msg/Imu",
    "/cab/joint_states": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}
Pass = list[tuple[str, list[int], list[bytes]]]


def _message(topic: str, k: int) -> bytes:
    if topic == "/clock":
        return bytes(serialize_message(Clock(clock=stamp(k * 1_000_000))))
    if topic == "/seat/imu":
        msg = Imu()
        msg.header.stamp = stamp(k * 1_000_000)
        msg.header.frame_id = "seat_link" + "x" * (k % 7)  # sizes vary
        msg.linear_acceleration.z = 9.81 + k
        return bytes(serialize_message(msg))
    state = JointState(name=["cab_z", "seat_z"], position=[0.001 * k, 0.0], velocity=[0.0, 1.0])
    state.header.stamp = stamp(k * 1_000_000)
    return bytes(serialize_message(state))


def passes(count: int, seed: int = 1) -> list[Pass]:
    """Recorder passes over the three topics: a few messages of each per pass, receive
    stamps ~0.2 ms apart in arrival order, so topics overlap in time within a pass (the
    recorder writes a pass topic by topic)."""
    rng = random.Random(seed)
    out: list[Pass] = []
    k, t = 0, 1_000_000_000
    while k < count:
        size = rng.randint(1, 30)
        arrivals = []
        for _ in range(size):
            for topic in TYPES:
                t += rng.randint(100_000, 300_000)
                arrivals.append((topic, t, _message(topic, k)))
            k += 1
        one: Pass = []
        for topic in TYPES:
            mine = [(ns, data) for name, ns, data in arrivals if name == topic]
            one.append((topic, [ns for ns, _ in mine], [data for _, data in mine]))
        out.append(one)
    return out


def _write(path: Path, how: str, all_passes: list[Pass], **kwargs: Any) -> None:
    with BagWriter(path, **kwargs) as writer:
        for topic, msgtype in TYPES.items():
            writer.add_topic(topic, msgtype)
        for one in all_passes:
            if how == "pass":
                writer.write_pass(one)
                continue
            for topic, stamps, datas in one:
                if how == "batch":
                    writer.write_pass([(topic, stamps, datas)], whole_pass=False)
                else:
                    for ns, data in zip(stamps, datas, strict=True):
                        writer.write(topic, ns, data)


def _files(bag: Path) -> dict[str, bytes]:
    """Every file of the bag, the bag's own name masked (it is in the file names, in the
    files' metadata and in metadata.yaml), so two bags of names of one length compare
    byte for byte."""
    mask = "#" * len(bag.name)
    return {
        p.name.replace(bag.name, mask): p.read_bytes().replace(bag.name.encode(), mask.encode())
        for p in sorted(bag.iterdir())
    }


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    with AnyReader([bag]) as reader:
        return sorted((c.topic, ns, bytes(raw)) for c, ns, raw in reader.messages())


SPLITS = [
    {},
    {"compress": True},
    {"max_duration_ns": 300_000_000},
    {"max_size_bytes": 400_000},
    {"max_size_bytes": 400_000, "compress": True},
]


@pytest.mark.parametrize("kwargs", SPLITS, ids=lambda k: ",".join(k) or "plain")
def test_write_batch_writes_the_bytes_of_write(tmp_path: Path, kwargs: dict[str, Any]) -> None:
    all_passes = passes(6000)
    _write(tmp_path / "write", "write", all_passes, **kwargs)
    _write(tmp_path / "batch", "batch", all_passes, **kwargs)
    one, batch = _files(tmp_path / "write"), _files(tmp_path / "batch")
    assert one == batch
    split = "max_duration_ns" in kwargs or "max_size_bytes" in kwargs
    assert len(one) > 4 if split else len(one) == 2  # the .mcap files and metadata.yaml


def test_sqlite3_batches_go_message_by_message(tmp_path: Path) -> None:
    all_passes = passes(600)
    kwargs: dict[str, Any] = {"storage": Storage.SQLITE3, "max_duration_ns": 100_000_000}
    _write(tmp_path / "one", "write", all_passes, **kwargs)
    _write(tmp_path / "batch", "pass", all_passes, **kwargs)
    assert _messages(tmp_path / "one") == _messages(tmp_path / "batch")
    assert len(list((tmp_path / "batch").glob("*.db3"))) > 3


@pytest.mark.parametrize("kwargs", SPLITS, ids=lambda k: ",".join(k) or "plain")
def test_write_pass_writes_the_messages_of_write(tmp_path: Path, kwargs: dict[str, Any]) -> None:
    all_passes = passes(6000)
    _write(tmp_path / "write", "write", all_passes, **kwargs)
    _write(tmp_path / "pass_", "pass", all_passes, **kwargs)
    assert _messages(tmp_path / "write") == _messages(tmp_path / "pass_")
    if "max_size_bytes" not in kwargs:  # chunks closing later move the size splits
        meta = [_files(tmp_path / b)["metadata.yaml"] for b in ("write", "pass_")]
        assert meta[0] == meta[1]


@pytest.mark.parametrize("compress", [False, True])
def test_write_pass_closes_chunks_between_passes(tmp_path: Path, compress: bool) -> None:
    """Every chunk (what a SIGKILLed recorder leaves on disk) holds whole passes."""
    all_passes = passes(12000)
    _write(tmp_path / "pass", "pass", all_passes, compress=compress)
    pass_of = {ns: i for i, one in enumerate(all_passes) for _, stamps, _ in one for ns in stamps}
    size = Counter(pass_of.values())
    (file,) = (tmp_path / "pass").glob("*.mcap")
    with file.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert len(summary.chunk_indexes) > 3
        for index in summary.chunk_indexes:  # the stamps increase pass by pass: disjoint
            seen: Counter[int] = Counter()
            for _, _, message in reader.iter_messages(
                starting_at=index.message_start_time, ending_at=index.message_end_time
            ):
                seen[pass_of[message.log_time]] += 1
            assert all(seen[i] == size[i] for i in seen), index


def test_duration_split_with_topics_out_of_order(tmp_path: Path) -> None:
    """Written topic by topic, a file's stamps are not in order; no file may still span
    the split duration from its earliest to its latest stamp."""
    bag = tmp_path / "split"
    _write(bag, "pass", passes(6000, seed=7), max_duration_ns=250_000_000)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert len(info["files"]) > 5
    for entry in info["files"]:
        assert entry["duration"]["nanoseconds"] < 250_000_000, entry


def test_write_batch_refuses_mismatched_lists(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as writer:
        writer.add_topic("/clock", TYPES["/clock"])
        with pytest.raises(Exception, match="2 stamps for 1 messages"):
            writer.write_pass([("/clock", [1, 2], [_message("/clock", 1)])])


class _HeldWriter(BagWriter):
    """A BagWriter whose writer thread stops in its first pass until released."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.entered = threading.Event()
        self.release = threading.Event()

    def write_pass(self, batches: Any) -> None:
        self.entered.set()
        assert self.release.wait(30.0)
        super().write_pass(batches)


def test_batch_cache_drops_what_does_not_fit_and_writes_the_rest(tmp_path: Path) -> None:
    """While the writer thread is held up, what would take the cache past max_messages is
    dropped (counted per topic, reported); what was kept is in the bag once it closes."""
    drops: list[tuple[str, int]] = []

    def on_drop(topic: str, stats: CacheStats) -> None:
        drops.append((topic, stats.dropped_total))

    writer = _HeldWriter(tmp_path / "cached")
    writer.open()
    cache = BatchCache(writer, max_messages=100, max_bytes=10**9, on_drop=on_drop)
    for topic, msgtype in TYPES.items():
        cache.add_topic(topic, msgtype, [])
    first, *rest = passes(300, seed=3)
    assert cache.put(first) == 0
    assert writer.entered.wait(30.0)  # the writer thread holds the first pass
    offered = Counter({topic: len(stamps) for topic, stamps, _ in first})
    kept = Counter(offered)
    room, dropped = 100, 0
    for one in rest:
        dropped += cache.put(one)
        for topic, stamps, _ in one:  # the model: messages in order while there is room
            offered[topic] += len(stamps)
            kept[topic] += min(room, len(stamps))
            room -= min(room, len(stamps))
    assert cache.queued == 100
    writer.release.set()
    cache.close()
    writer.close()
    assert cache.error is None
    assert dropped == cache.stats.dropped_total == sum(offered.values()) - sum(kept.values()) > 0
    assert drops and drops[-1][1] == dropped
    assert cache.stats.peak_messages == 100
    assert {t: offered[t] - kept[t] for t in TYPES} == {
        t: cache.stats.dropped.get(t, 0) for t in TYPES
    }
    info = yaml.safe_load((tmp_path / "cached" / "metadata.yaml").read_text())
    counts = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]
    }
    assert counts == dict(writer.counts) == dict(kept)


def test_batch_cache_counts_bytes_too(tmp_path: Path) -> None:
    writer = _HeldWriter(tmp_path / "bytes")
    writer.open()
    cache = BatchCache(writer, max_messages=10**6, max_bytes=20_000)
    for topic, msgtype in TYPES.items():
        cache.add_topic(topic, msgtype, [])
    first, *rest = all_passes = passes(400, seed=4)
    cache.put(first)
    assert writer.entered.wait(30.0)
    for one in rest:
        cache.put(one)
    assert 0 < cache.stats.peak_bytes <= 20_000
    assert cache.stats.dropped_total > 0
    writer.release.set()
    cache.close()
    writer.close()
    offered = sum(len(stamps) for one in all_passes for _, stamps, _ in one)
    assert sum(writer.counts.values()) + cache.stats.dropped_total == offered
