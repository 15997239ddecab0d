"""``vib-twin simulate`` when the disk fills, when the run fails and when it is stopped: one
failure path for every twin (issue 14).

A full disk is a file size limit (RLIMIT_FSIZE, set in the child only: CPython ignores
SIGXFSZ, so the write fails with EFBIG as a full disk's does with ENOSPC). The command must
exit 1 with one line naming the bag, the file and what it kept, and leave a bag whose
``metadata.yaml`` counts what a reader reads and that ``bag info`` and ``analyze`` take. A
run that raises or is stopped by a signal leaves a bag closed with everything written and
marked cut short in ``metadata.yaml``'s ``custom_data``.
"""

from __future__ import annotations

import resource
import signal
import subprocess
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import exe, vib_twin
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vib_twin.bag.encode import encode_bytes
from vib_twin.bag.metadata import CUT_SHORT
from vib_twin.bag.run_writer import write_run
from vib_twin.ros_interface import ClockColumns
from vib_twin.runs import Run, Segment, TopicBatch

MB = 1_000_000


def info(bag: Path) -> dict[str, object]:
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert isinstance(doc, dict)
    return doc


def meta_counts(bag: Path) -> dict[str, int]:
    topics = info(bag)["topics_with_message_count"]
    assert isinstance(topics, list)
    return {t["topic_metadata"]["name"]: t["message_count"] for t in topics}


def read_counts(bag: Path) -> dict[str, int]:
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return dict(Counter(c.topic for c, _, _ in reader.messages()))


def assert_true_and_readable(bag: Path, analyze: bool = True) -> dict[str, int]:
    """metadata.yaml counts what rosbags reads; bag info and analyze take the bag."""
    counts = meta_counts(bag)
    assert {t: n for t, n in counts.items() if n} == read_counts(bag)
    assert vib_twin("bag", "info", str(bag)).returncode == 0
    if analyze:
        assert vib_twin("analyze", str(bag)).returncode == 0
    return counts


def limited(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


@pytest.mark.parametrize(
    ("twin", "limit"),
    [
        (["cab_seat", "--scenario", "bumps_both_sides_4p4kmh"], 5 * MB),  # 20 MB bag
        (["isolation_table", "--scenario", "lcd_inspection_diagonal"], 10 * MB),  # 11 MB
        (["reflexion_joint", "--scenario", "yaw_test", "--duration", "5"], 14 * MB),  # 20 MB
        (["reflexion_joint", "--scenario", "forced_fx", "--duration", "2"], 3 * MB),  # 8 MB
        (["cab_seat", "--scenario", "flat_6kmh", "--storage", "sqlite3"], 3 * MB),
        (["cab_seat", "--scenario", "flat_6kmh", "--max-duration", "4"], 3 * MB),  # 5 MB files
        (["reflexion_joint", "--scenario", "yaw_test", "--duration", "8", "--compress"], 4 * MB),
    ],
    ids=["cab", "table", "yaw", "forced", "cab_sqlite3", "cab_split", "yaw_zstd"],
)
def test_a_full_disk_leaves_a_readable_bag_of_what_was_kept(
    tmp_path: Path, twin: list[str], limit: int
) -> None:
    bag = tmp_path / "full"
    done = subprocess.run(
        [exe("vib-twin"), "simulate", *twin, "--out", str(bag)],
        capture_output=True,
        text=True,
        preexec_fn=lambda: limited(limit),
        timeout=300,
    )
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.strip().splitlines()
    # sqlite3 reports a write past the limit as an I/O error, not as a full disk
    failed = "cannot write" if "sqlite3" in twin else "no space left writing"
    assert line.startswith(f"vib-twin: error: bag {bag}: {failed} {bag}/full"), line
    cause = "(sqlite3: disk I/O error" if "sqlite3" in twin else "([Errno 27] File too large)"
    assert f"{cause}" in line and "writing stopped; the bag holds " in line, line
    assert done.stdout == ""
    counts = assert_true_and_readable(bag)
    kept = sum(counts.values())
    assert f"the bag holds {kept} of the " in line
    assert kept > 0 and counts["/vib_twin/config"] == 1
    assert failed in str(info(bag)["custom_data"][CUT_SHORT])  # type: ignore[index]
    assert all(f.stat().st_size <= limit for f in bag.iterdir())


def _clock_segments(fail_after: int) -> Iterator[Segment]:
    """Segments of 200 clock messages (1 ms apart); the run fails after ``fail_after``."""
    for s in range(10):
        if s == fail_after:
            raise RuntimeError("the model diverged")
        stamps = (np.arange(200, dtype=np.int64) + 200 * s) * 1_000_000
        batch = TopicBatch("/clock", stamps, encode_bytes(ClockColumns(stamps)))
        yield Segment((batch,), 200)


@pytest.mark.parametrize("max_duration_ns", [None, 150_000_000])
def test_a_run_that_fails_midway_leaves_a_bag_marked_cut_short(
    tmp_path: Path, max_duration_ns: int | None
) -> None:
    bag = tmp_path / "failed"
    clock = {"/clock": "rosgraph_msgs/msg/Clock"}
    with pytest.raises(RuntimeError, match="the model diverged") as failed:
        write_run(bag, Run((), _clock_segments(3)), clock, clock, max_duration_ns=max_duration_ns)
    (note,) = failed.value.__notes__
    assert note.startswith(f"bag {bag}: cut short (RuntimeError: the model diverged)"), note
    assert "it holds the 600 messages written" in note
    assert meta_counts(bag) == {"/clock": 600} == read_counts(bag)  # every one written
    assert info(bag)["custom_data"] == {CUT_SHORT: "RuntimeError: the model diverged"}
    assert vib_twin("bag", "info", str(bag)).returncode == 0
    # a run that fails before its first segment leaves nothing
    with pytest.raises(RuntimeError):
        write_run(tmp_path / "never", Run((), _clock_segments(0)), clock, clock)
    assert not (tmp_path / "never").exists()


def test_a_complete_bag_is_not_marked(tmp_path: Path) -> None:
    bag = tmp_path / "whole"
    assert vib_twin("simulate", "cab_seat", "--scenario", "flat_6kmh", "--duration", "0.2",
                    "--out", str(bag)).returncode == 0  # fmt: skip
    assert info(bag)["custom_data"] is None


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_closes_the_bag_marked_cut_short(
    tmp_path: Path, sig: signal.Signals, status: int
) -> None:
    bag = tmp_path / "stopped"
    run = subprocess.Popen(
        [exe("vib-twin"), "simulate", "reflexion_joint", "--scenario", "yaw_test",
         "--duration", "120", "--max-duration", "1", "--out", str(bag)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not (bag / "stopped_3.mcap").exists():  # 3 s: more than the analysis needs
            assert run.poll() is None and time.monotonic() < deadline, run.communicate()
            time.sleep(0.05)
        run.send_signal(sig)
        _, stderr = run.communicate(timeout=60)
    finally:
        run.kill()
    assert run.returncode == status, stderr
    (line,) = stderr.strip().splitlines()
    why = "interrupted (SIGINT)" if sig == signal.SIGINT else "terminated (SIGTERM)"
    assert line.startswith(f"vib-twin: {why.split()[0]}: bag {bag}: cut short ({why})"), line
    assert info(bag)["custom_data"] == {CUT_SHORT: why}
    counts = assert_true_and_readable(bag)
    assert f"it holds the {sum(counts.values())} messages written" in line
