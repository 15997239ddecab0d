"""The recorder over DDS: SIGKILL mid-run then ``bag reindex``, split bags, compression.

Bags are checked with the independent ``mcap`` reader and with rosbags' AnyReader.
"""

from __future__ import annotations

import signal
import subprocess
import time
from collections import Counter
from pathlib import Path
from typing import Any

import yaml
from conftest import exe, vib_twin
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

TOPICS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"]


def bag_cmd(*args: str) -> subprocess.CompletedProcess[str]:
    return vib_twin(*args, check=False)


def mcap_counts(files: list[Path]) -> tuple[Counter[str], dict[str, list[int]]]:
    counts: Counter[str] = Counter()
    stamps: dict[str, list[int]] = {}
    for path in files:
        with path.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            assert reader.get_summary() is not None, f"{path} has no summary"
            for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
                counts[channel.topic] += 1
                if channel.topic == "/seat/imu":
                    s = msg.header.stamp
                    stamps.setdefault(channel.topic, []).append(s.sec * 10**9 + s.nanosec)
    return counts, stamps


def meta_counts(bag: Path) -> dict[str, int]:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }


def rosbags_counts(bag: Path) -> dict[str, int]:
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        seen: Counter[str] = Counter(c.topic for c, _, _ in reader.messages())
        for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/clock"]):
            reader.deserialize(raw, c.msgtype)  # decodes
    return dict(seen)


def start(cmd: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)


def stop_all(*procs: subprocess.Popen[Any]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sigkilled_recorder_loses_at_most_a_second_after_reindex(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "killed"
    rec = start([exe("bag_recorder"), "-o", str(out), *TOPICS], ros_env)
    sim = start([exe("cab_seat_sim"), "--ros-args", "-p", "wait_for_subscribers:=1"], ros_env)
    try:
        deadline = time.monotonic() + 20.0  # until > 2 s of data reached the file
        while time.monotonic() < deadline:
            if sum(f.stat().st_size for f in out.glob("*.mcap")) > 2_500_000:
                break
            time.sleep(0.1)
        time.sleep(0.3)  # kill between two chunk flushes
        killed_at = time.time()  # bag times are receive times on this clock
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=5)
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=5)
    finally:
        stop_all(sim, rec)
    assert rec.returncode == -signal.SIGKILL
    (damaged,) = out.glob("*.mcap")
    assert not (out / "metadata.yaml").exists()
    raw = damaged.read_bytes()
    assert not raw.endswith(b"\x89MCAP\x30\r\n"), "a killed writer leaves no footer"

    result = bag_cmd("bag", "reindex", str(out))
    assert result.returncode == 0, result.stderr
    assert (out / (damaged.name + ".damaged")).read_bytes() == raw  # original kept as it was
    files = sorted(out.glob("*.mcap"))
    counts, stamps = mcap_counts(files)
    assert meta_counts(out) == dict(counts) == rosbags_counts(out)
    seat = sorted(stamps["/seat/imu"])
    # the sim stamps sample k at k ms from 0 and publishes in real time: every sample up to
    # the last recovered one is there, and the last one is within a second of the kill
    assert seat[0] == 0 and seat == [k * 1_000_000 for k in range(len(seat))]
    for topic in TOPICS:
        assert abs(counts[topic] - len(seat)) <= 2, (topic, counts)
    last_received = max(_log_times(files))
    lost_s = killed_at - last_received * 1e-9
    print(
        f"SIGKILL loss: {len(seat)} samples ({len(seat) / 1000:.3f} s) recovered, "
        f"last received {lost_s:.3f} s before the kill"
    )
    assert 0.0 <= lost_s <= 1.0, lost_s
    assert len(seat) > 2000


def _log_times(files: list[Path]) -> list[int]:
    times = []
    for path in files:
        with path.open("rb") as f:
            times += [m.log_time for _, _, m in make_reader(f).iter_messages()]
    return times


def test_split_compressed_bag_reads_as_one(tmp_path: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "split"
    rec = start(
        [
            exe("bag_recorder"),
            "-o",
            str(out),
            "--all",
            "--compress",
            "--max-duration",
            "1.0",
            "--max-cache-messages",
            "50000",
        ],
        ros_env,
    )
    try:
        sim = subprocess.run(
            [
                exe("cab_seat_sim"),
                "--ros-args",
                "-p",
                "wait_for_subscribers:=1",
                "-p",
                "duration:=3.5",
            ],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert sim.returncode == 0, sim.stderr
        time.sleep(0.5)
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=5)
    finally:
        stop_all(rec)
    assert rec.returncode == 0
    stderr = rec.stderr.read() if rec.stderr else ""
    assert "dropped" not in stderr
    files = sorted(out.glob("*.mcap"))
    assert [f.name for f in files] == [f"split_{i}.mcap" for i in range(len(files))]
    assert len(files) >= 4  # 3.5 s of bag time in 1 s files
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == [f.name for f in files]
    assert [f["path"] for f in info["files"]] == [f.name for f in files]
    for entry in info["files"][:-1]:
        assert entry["duration"]["nanoseconds"] < 1_000_000_000
    counts, stamps = mcap_counts(files)
    for f in files:
        with f.open("rb") as fh:
            summary = make_reader(fh).get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert meta_counts(out) == dict(counts) == rosbags_counts(out)
    for topic in TOPICS:
        assert counts[topic] == 3501, (topic, counts)
    assert sorted(stamps["/seat/imu"]) == [k * 1_000_000 for k in range(3501)]
    # and the analysis reads the split bag like any other
    analysis = vib_twin("analyze", str(out), "--json")
    assert "seat" in analysis.stdout
