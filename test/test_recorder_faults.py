"""The recorder and the bag writers under faults: a full disk (a file size limit, a real
full filesystem), SIGTERM, and output bags that exist already.

A write past RLIMIT_FSIZE fails with EFBIG like a write to a full disk with ENOSPC (Python
ignores SIGXFSZ, so the write fails instead of killing the process); the limit is set on
the child process, never on the test process. Bags are read with the independent ``mcap``
reader and with rosbags' AnyReader, and their ``metadata.yaml`` must count exactly what the
readers find.
"""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import StderrLines, exe, vib_twin
from conftest import stop as conftest_stop
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vib_twin.bag.encode import encode_bytes
from vib_twin.bag.errors import BagError, BagWriteError
from vib_twin.bag.metadata import CUT_SHORT
from vib_twin.bag.reindex import reindex
from vib_twin.bag.run_writer import write_run
from vib_twin.bag.writer import BagWriter, Storage
from vib_twin.ros_interface import ClockColumns
from vib_twin.runs import Run, Segment, TopicBatch

TOPICS = ["/seat/imu", "/clock"]
CLOCK = "rosgraph_msgs/msg/Clock"
MS = 1_000_000
T0 = 1_000_000_000  # bag time of the first message written by clock_passes
PER_PASS = 100


# --- reading bags ----------------------------------------------------------------------


def meta_counts(bag: Path) -> dict[str, int]:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert info["message_count"] == sum(counts.values())
    return counts


def rosbags_counts(bag: Path) -> dict[str, int]:
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return dict(Counter(c.topic for c, _, _ in reader.messages()))


def mcap_stamps(bag: Path) -> dict[str, list[int]]:
    """Every message's stamp (header, or the clock itself) per topic, read with ``mcap``."""
    stamps: dict[str, list[int]] = {}
    for path in sorted(bag.glob("*.mcap")):
        with path.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
                t = msg.clock if channel.topic == "/clock" else msg.header.stamp
                stamps.setdefault(channel.topic, []).append(t.sec * 10**9 + t.nanosec)
    return stamps


def assert_gap_free_from_zero(stamps: dict[str, list[int]], topics: list[str]) -> int:
    """Each topic holds samples 0, 1, 2 ... ms with none missing, all about as many; the
    number of samples."""
    n = len(stamps[topics[0]])
    for topic in topics:
        got = sorted(stamps[topic])
        assert got == [k * MS for k in range(len(got))], f"{topic}: not samples 0..n-1"
        assert abs(len(got) - n) <= 2, (topic, len(got), n)
    return n


def error_lines(stderr: str) -> list[str]:
    assert "Traceback" not in stderr, stderr
    return [line for line in stderr.splitlines() if "error" in line.lower()]


# --- a deterministic writer load -------------------------------------------------------


def clock_data(k: int) -> bytes:
    """rosgraph_msgs/Clock of sample k (k ms) in CDR: encapsulation header, sec, nanosec."""
    return struct.pack("<4siI", b"\x00\x01\x00\x00", k // 1000, k % 1000 * MS)


def clock_passes(writer: BagWriter, passes: int) -> None:
    """``passes`` recorder passes of PER_PASS clock messages, each flushed: one MCAP chunk
    (or one sqlite3 commit) per pass, the same bytes every time."""
    writer.add_topic("/clock", CLOCK)
    for p in range(passes):
        ks = range(p * PER_PASS, (p + 1) * PER_PASS)
        writer.write_pass([("/clock", [T0 + k * MS for k in ks], [clock_data(k) for k in ks])])
        writer.flush()


# Runs in a child process (importing as little as it can: it starts in ~0.5 s): writes a
# probe bag of 5 passes like clock_passes, unlimited, then each case (bag, storage, limit):
# clock_passes under RLIMIT_FSIZE (soft, lifted again after it) of ``limit`` bytes, or for
# mcap of ``limit`` bytes past the end of the probe's 4th chunk; prints the errors.
_LIMITED = """
import json, resource, struct, sys
from pathlib import Path
from mcap.reader import make_reader
from vib_twin.bag.errors import BagWriteError
from vib_twin.bag.writer import BagWriter, Storage

def clock_passes(writer, passes):  # as in test_recorder_faults, the same bytes
    writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    for p in range(passes):
        ks = range(p * 100, (p + 1) * 100)
        data = [struct.pack("<4siI", b"\\0\\1\\0\\0", k // 1000, k % 1000 * 10**6) for k in ks]
        writer.write_pass([("/clock", [10**9 + k * 10**6 for k in ks], data)])
        writer.flush()

probe, cases = Path(sys.argv[1]), json.loads(sys.argv[2])
with BagWriter(probe) as writer:
    clock_passes(writer, 5)
with (probe / "probe.mcap").open("rb") as f:
    chunk = make_reader(f).get_summary().chunk_indexes[3]
fourth_end = chunk.chunk_start_offset + chunk.chunk_length + chunk.message_index_length
errors = {}
for bag, storage, limit in cases:
    limit += fourth_end if storage == "mcap" else 0
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    try:
        with BagWriter(Path(bag), Storage(storage)) as writer:
            clock_passes(writer, 50)
        errors[bag] = ""
    except BagWriteError as exc:
        errors[bag] = str(exc)
    resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY,) * 2)
print(json.dumps(errors))
"""


def write_limited(
    probe: Path, cases: list[tuple[Path, str, int]], env: dict[str, str]
) -> dict[str, str]:
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            _LIMITED,
            str(probe),
            json.dumps([(str(b), s, n) for b, s, n in cases]),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    errors: dict[str, str] = json.loads(result.stdout.strip().splitlines()[-1])
    return errors


def chunk_ends(bag: Path) -> list[int]:
    """Where each chunk of the bag's MCAP file ends, its message indexes included."""
    (path,) = bag.glob("*.mcap")
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [
        c.chunk_start_offset + c.chunk_length + c.message_index_length
        for c in summary.chunk_indexes
    ]


# A real publisher (a twin takes ~7 s to start here, this ~1 s): sample k, at k ms on the
# wall clock, is an Imu stamped k ms (its frame id padded to ~1.3 kB: ~1.3 MB/s) and a Clock
# of k ms, published reliably once the recorder subscribed to both; after ``argv[1]``
# samples it waits until the recorder acknowledged them all and prints how many it sent.
_PUBLISHER = """
import sys, time
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
rclpy.init()
node = Node("fault_publisher")
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
pubs = [node.create_publisher(Imu, "/seat/imu", qos), node.create_publisher(Clock, "/clock", qos)]
while min(p.get_subscription_count() for p in pubs) < 1:
    time.sleep(0.01)
imu, clock = Imu(), Clock()
imu.header.frame_id = "seat_link" + "x" * 1300
n, k, start = int(sys.argv[1]), 0, time.monotonic()
while k < n:
    due = min(n, int((time.monotonic() - start) * 1000) + 1)
    while k < due:
        imu.header.stamp.sec, imu.header.stamp.nanosec = k // 1000, k % 1000 * 1_000_000
        clock.clock = imu.header.stamp
        pubs[0].publish(imu)
        pubs[1].publish(clock)
        k += 1
    time.sleep(0.0005)
acked = all(p.wait_for_all_acked(Duration(seconds=10)) for p in pubs)
print(f"published {n} samples" + ("" if acked else ", not all acknowledged"), flush=True)
"""


def publisher(samples: int, env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", _PUBLISHER, str(samples)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop(*procs: subprocess.Popen[str]) -> None:
    conftest_stop(*procs, timeout=10.0)  # a recorder closing a bag on a slow disk


# --- a full disk -------------------------------------------------------------------------


def test_recorder_on_a_full_disk_stops_with_one_line_and_a_readable_bag(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "full"
    limit = 1_500_000  # ~1.1 s of the publisher; a chunk every 0.5 s
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(out), *TOPICS],
        env=ros_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    resource.prlimit(rec.pid, resource.RLIMIT_FSIZE, (limit, limit))
    logs = StderrLines(rec)
    pub = publisher(60_000, ros_env)
    try:
        rec.wait(timeout=90)  # it stops by itself once the limit is reached
    finally:
        stop(pub, rec)
    stderr = logs.text()
    assert rec.returncode == 1, stderr
    counts = meta_counts(out)
    total = sum(counts.values())
    (line,) = error_lines(stderr)
    assert line.startswith(
        f"bag_recorder: error: bag {out}: no space left writing {out / 'full.mcap'} "
        f"([Errno 27] File too large): writing stopped; the bag holds {total} of the "
    ), line
    assert "reindex" not in line  # the bag is complete as it is
    stamps = mcap_stamps(out)
    assert {t: len(s) for t, s in stamps.items()} == counts == rosbags_counts(out)
    with (out / "full.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == total
    # what was kept is everything published up to a chunk boundary, none missing
    assert assert_gap_free_from_zero(stamps, TOPICS) >= 100
    assert (out / "full.mcap").stat().st_size <= limit
    assert sorted(p.name for p in out.iterdir()) == ["full.mcap", "metadata.yaml"]
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"][CUT_SHORT].startswith("no space left writing full.mcap")
    assert vib_twin("bag", "info", str(out)).returncode == 0  # (analyze: no config topic)


def test_the_end_of_a_file_cut_back_on_a_full_disk(tmp_path: Path, ros_env: dict[str, str]) -> None:
    """The file is cut after its last whole chunk; then the summary, or if that does not
    fit an end without summary, or if not even that, no end (``bag reindex`` adds it)."""
    probe = tmp_path / "probe"
    # bytes past the end of the 4th chunk (4 passes of PER_PASS messages) for mcap
    cases = {
        "complete": 4000,  # the 5th chunk (~6 kB) fails part-way, freeing 4 kB
        "no_summary": 100,  # a summary needs ~2 kB; DataEnd + footer 50 bytes
        "no_footer": 30,
        "sqlite": 100_000,
    }
    errors = write_limited(
        probe,
        [(tmp_path / n, "sqlite3" if n == "sqlite" else "mcap", b) for n, b in cases.items()],
        ros_env,
    )
    assert meta_counts(probe) == {"/clock": 5 * PER_PASS}
    for name in cases:
        bag = tmp_path / name
        error = errors[str(bag)]
        # sqlite3 reports a write past the limit as an I/O error, a full disk as SQLITE_FULL
        assert error.startswith(f"bag {bag}: no space left writing {bag}/") or (
            name == "sqlite"
            and error.startswith(
                f"bag {bag}: cannot write {bag}/sqlite.db3 (sqlite3: disk I/O error"
            )
        ), error
        assert not (bag / ".space_reserve").exists()
        if name == "sqlite":
            # rolled back to its last commit (one per pass): an sqlite3 database that opens
            (db,) = bag.glob("*.db3")
            with sqlite3.connect(db) as conn:
                assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
                stored = [
                    row[0] for row in conn.execute("SELECT timestamp FROM messages ORDER BY id")
                ]
            n = meta_counts(bag)["/clock"]
            assert n > 0 and n % PER_PASS == 0
            assert stored == [T0 + k * MS for k in range(n)] and rosbags_counts(bag) == {
                "/clock": n
            }
            continue
        assert "the bag holds 400 of the 500 messages written (bag time 1.000 to 1.399 s" in error
        assert "the last 100 did not reach the file whole and are lost" in error
        assert meta_counts(bag) == {"/clock": 400}
        file = bag / f"{name}.mcap"
        with file.open("rb") as f:
            ending = f.read()[-8:]
        if name == "no_footer":
            assert ending != b"\x89MCAP0\r\n"
            assert error.endswith(
                f"; {name}.mcap ends without a footer; once space is free run "
                f"`vib-twin bag reindex {bag}`"
            ), error
            reindex(bag)
        elif name == "no_summary":
            assert "ends without a summary (readers scan it)" in error
            with file.open("rb") as f:
                assert make_reader(f).get_summary() is None
        else:
            assert "ends without" not in error and "reindex" not in error
            assert chunk_ends(bag) == chunk_ends(probe)[:4]
        stamps = mcap_stamps(bag)
        assert stamps["/clock"] == [k * MS for k in range(400)]
        assert meta_counts(bag) == {"/clock": 400} == rosbags_counts(bag)


@pytest.fixture
def small_filesystem(tmp_path: Path) -> Iterator[Path]:
    """A 256 kB tmpfs (skipped where mounting is not permitted)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)],
        capture_output=True,
        text=True,
    )
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_run_writer_on_a_really_full_filesystem(small_filesystem: Path) -> None:
    """``vib-twin simulate``'s path: the recorder's failure, a bag of the whole chunks. (A
    run of unknown length whose first segment fits: a whole run too big for the disk is
    refused before its bag exists.)"""
    bag = small_filesystem / "bag"
    with pytest.raises(BagError, match=r"would take about 11.\d MiB on disk \(uncompressed\)"):
        write_run(bag, _run(200_000), CLOCKS, CLOCKS)  # ~9 MB
    assert not bag.exists()
    with pytest.raises(BagWriteError) as failed:
        write_run(bag, _run(200_000, 2000), CLOCKS, CLOCKS)
    error = str(failed.value)
    assert error.startswith(
        f"bag {bag}: no space left writing {bag}/bag.mcap ([Errno 28] No space left on device)"
        ": writing stopped; the bag holds "
    ), error
    assert error.endswith("; free space (or write elsewhere) and run again"), error
    n = meta_counts(bag)["/clock"]
    assert n == failed.value.kept_messages  # no 1 MiB chunk fits in 256 kB
    assert rosbags_counts(bag) == ({"/clock": n} if n else {})
    assert mcap_stamps(bag).get("/clock", []) == [k * MS for k in range(n)]


@pytest.mark.parametrize("storage", [Storage.MCAP, Storage.SQLITE3])
def test_writer_on_a_really_full_filesystem(small_filesystem: Path, storage: Storage) -> None:
    bag = small_filesystem / "bag"
    with pytest.raises(BagWriteError) as failed:
        with BagWriter(bag, storage) as writer:
            clock_passes(writer, 1000)  # ~6 MB: far more than fits
    error = str(failed.value)
    cause = "[Errno 28] No space left on device" if storage == Storage.MCAP else "SQLITE_FULL"
    assert error.startswith(f"bag {bag}: no space left writing {bag}/bag"), error
    assert cause in error and "free space" in error and "reindex" not in error
    n = meta_counts(bag)["/clock"]
    assert n > 0 and n % PER_PASS == 0 and n == failed.value.kept_messages
    assert rosbags_counts(bag) == {"/clock": n}
    if storage == Storage.MCAP:
        assert mcap_stamps(bag)["/clock"] == [k * MS for k in range(n)]
    assert sorted(p.name for p in bag.iterdir()) == ["bag" + storage_ext(storage), "metadata.yaml"]


def storage_ext(storage: Storage) -> str:
    return ".mcap" if storage == Storage.MCAP else ".db3"


# --- signals -----------------------------------------------------------------------------


def test_sigterm_keeps_every_message_published_and_force_replaces_an_old_bag(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "rec"
    with BagWriter(out) as old:
        clock_passes(old, 1)
    refused = subprocess.run(
        [exe("bag_recorder"), "-o", str(out), *TOPICS],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        f"error: output bag {out} already exists; pass --force to overwrite it, "
        "or choose another path"
    ]
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(out), "--force", *TOPICS],
        env=ros_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    logs = StderrLines(rec)
    pub = publisher(1000, ros_env)
    try:
        sent, errors = pub.communicate(timeout=120)
        assert pub.returncode == 0, errors
        assert sent == "published 1000 samples\n"  # and the recorder acknowledged them all
        rec.send_signal(signal.SIGTERM)
        rec.wait(timeout=10)
    finally:
        stop(pub, rec)
    stderr = logs.text()
    assert rec.returncode == 0, stderr
    published = dict.fromkeys(TOPICS, 1000)
    printed = ", ".join(f"{t}: {n}" for t, n in sorted(published.items()))
    assert f"bag_recorder: wrote {out} [rec.mcap] ({printed})\n" in stderr, stderr
    stamps = mcap_stamps(out)
    assert {t: len(s) for t, s in stamps.items()} == published
    assert meta_counts(out) == published == rosbags_counts(out)
    assert assert_gap_free_from_zero(stamps, TOPICS) == 1000
    assert sorted(p.name for p in out.iterdir()) == ["metadata.yaml", "rec.mcap"]  # old gone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec"]  # nothing left aside


# --- output bags that exist --------------------------------------------------------------


def _tree(path: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()
    }


def _snapshot(path: Path) -> object:
    """What is at ``path``: a link's target, a directory's files, a file's bytes."""
    if path.is_symlink():
        return os.readlink(path)
    return _tree(path) if path.is_dir() else path.read_bytes()


CLOCKS = {"/clock": CLOCK}


def _run(n: int, segment: int | None = None) -> Run:
    """A run of ``n`` clock messages, 1 ms apart, in segments of ``segment`` (None: one)."""
    stamps = np.arange(n, dtype=np.int64) * MS
    step = segment or n

    def batch(part: np.ndarray) -> TopicBatch:
        return TopicBatch("/clock", part, encode_bytes(ClockColumns(part)))

    parts = [stamps[k : k + step] for k in range(0, n, step)]
    return Run((), iter([Segment((batch(part),), len(part)) for part in parts]))


def test_an_existing_output_is_refused_without_overwrite(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        clock_passes(writer, 1)
    before = _tree(bag)
    message = (
        f"output bag {bag} already exists; pass --force to overwrite it, or choose another path"
    )
    with pytest.raises(BagError) as refused:
        BagWriter(bag, Storage.SQLITE3)
    assert str(refused.value) == message
    with pytest.raises(BagError) as refused:
        write_run(bag, _run(3), CLOCKS, CLOCKS)
    assert str(refused.value) == message
    assert _tree(bag) == before


@pytest.mark.parametrize("way", ["writer", "batch"])
def test_overwrite_replaces_a_bag_once_the_new_one_started(tmp_path: Path, way: str) -> None:
    bag = tmp_path / "bag"
    with BagWriter(bag, Storage.SQLITE3) as writer:
        clock_passes(writer, 2)
    if way == "writer":
        with BagWriter(bag, overwrite=True) as writer:
            clock_passes(writer, 1)
    else:
        assert write_run(bag, _run(7), CLOCKS, CLOCKS, overwrite=True) == 7
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert meta_counts(bag) == {"/clock": PER_PASS if way == "writer" else 7}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # nothing left aside
    # an empty directory holds nothing to lose
    empty = tmp_path / "empty"
    empty.mkdir()
    with BagWriter(empty, overwrite=True) as writer:
        clock_passes(writer, 1)
    assert meta_counts(empty) == {"/clock": PER_PASS}


def test_overwrite_never_replaces_what_is_not_a_bag(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as writer:
        clock_passes(writer, 1)
    mixed = tmp_path / "mixed"
    shutil.copytree(tmp_path / "bag", mixed)
    (mixed / "notes.txt").write_text("my notes")
    (mixed / "plots").mkdir()
    plain = tmp_path / "results"
    plain.mkdir()
    (plain / "metadata.yaml.bak").write_text("x")  # a bag's leftovers, but no bag
    file = tmp_path / "run.mcap"
    file.write_bytes(b"not a directory")
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "bag")
    reasons = {
        mixed: "holds notes.txt, plots, which no bag writer makes",
        plain: "holds no metadata.yaml, .mcap or .db3 file",
        file: "is a file, not a bag directory",
        link: "is a symbolic link, not a bag directory",
    }
    before = {path: _snapshot(path) for path in reasons}
    for path, reason in reasons.items():
        message = (
            f"output bag {path} exists and {reason}; not overwriting it, even with --force: "
            "choose another path"
        )
        with pytest.raises(BagError) as refused:
            BagWriter(path, overwrite=True)
        assert str(refused.value) == message
        with pytest.raises(BagError) as refused:
            write_run(path, _run(2), CLOCKS, CLOCKS, overwrite=True)
        assert str(refused.value) == message
    assert {path: _snapshot(path) for path in reasons} == before


@pytest.mark.parametrize("way", ["writer", "batch"])
def test_old_bag_is_kept_when_the_new_one_cannot_start(tmp_path: Path, way: str) -> None:
    # a directory name that fits (255 bytes at most) whose file name does not
    bag = tmp_path / ("b" * 252)
    bag.mkdir()
    with BagWriter(tmp_path / "x") as writer:
        clock_passes(writer, 1)
    for p in (tmp_path / "x").iterdir():
        p.rename(bag / p.name)
    before = _tree(bag)
    with pytest.raises(
        BagError, match=f"cannot create bag( file)? {re.escape(str(bag))}"
    ) as failed:
        if way == "writer":
            BagWriter(bag, overwrite=True).open()
        else:
            write_run(bag, _run(2), CLOCKS, CLOCKS, overwrite=True)
    assert "File name too long" in str(failed.value)
    assert _tree(bag) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["x", bag.name])


def test_a_bag_directory_may_hold_what_bag_tools_leave(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        clock_passes(writer, 1)
    for name in ("metadata.yaml.bak", "metadata.yaml.bak.2", "bag.mcap.damaged", "old.db3-journal"):
        (bag / name).write_text("")
    (bag / ".reindex_bag").mkdir()
    with BagWriter(bag, overwrite=True) as writer:
        clock_passes(writer, 2)
    assert sorted(os.listdir(bag)) == ["bag.mcap", "metadata.yaml"]
    assert meta_counts(bag) == {"/clock": 2 * PER_PASS}
