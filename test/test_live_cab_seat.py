"""Real rclpy nodes over DDS: the launcher, the recorder, Ctrl-C, bad parameters.

Bags are read with the independent ``mcap`` reader, not with our own code.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import (
    StderrLines,
    assert_same_numbers,
    cab_seat_rounding,
    child_pid,
    exe,
    stop,
    vib_twin,
)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

SCENARIO = "bumps_both_sides_4p4kmh"
TOPICS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"]


def mcap_file(bag: Path) -> Path:
    files = sorted(bag.glob("*.mcap"))
    assert len(files) == 1, f"expected one .mcap in {bag}, found {files}"
    return files[0]


def read_bag(bag: Path) -> dict[str, list[Any]]:
    """Every message of the bag's one MCAP file, decoded by ``mcap_ros2``, by topic."""
    path = mcap_file(bag)
    st = path.stat()
    # decoding is pure Python (~10 s for a live cab run here): several tests read one bag
    decoded = _decoded(path.resolve(), st.st_mtime_ns, st.st_size)
    return defaultdict(list, {topic: list(msgs) for topic, msgs in decoded.items()})


@functools.lru_cache(maxsize=4)
def _decoded(path: Path, mtime_ns: int, size: int) -> dict[str, list[Any]]:
    by_topic: dict[str, list[Any]] = defaultdict(list)
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            by_topic[channel.topic].append(msg)
    return by_topic


def ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def imu_rows(msgs: list[Any]) -> np.ndarray:
    return np.array(
        [
            [
                ns(m.header.stamp),
                m.linear_acceleration.x,
                m.linear_acceleration.y,
                m.linear_acceleration.z,
                m.angular_velocity.x,
                m.angular_velocity.y,
                m.orientation.x,
                m.orientation.y,
                m.orientation.w,
            ]
            for m in msgs
        ]
    )


def joint_rows(msgs: list[Any]) -> np.ndarray:
    return np.array([[ns(m.header.stamp), *m.position, *m.velocity] for m in msgs])


@pytest.fixture(scope="module")
def live_bag(
    tmp_path_factory: pytest.TempPathFactory, ros_env: dict[str, str], repo_root: Path
) -> Path:
    out = tmp_path_factory.mktemp("live") / "cab_seat_live"
    result = subprocess.run(
        ["bash", str(repo_root / "launch" / "cab_seat.sh"), SCENARIO, str(out)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=repo_root,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == str(out)
    return out


@pytest.fixture(scope="module")
def offline_bag(tmp_path_factory: pytest.TempPathFactory, ros_env: dict[str, str]) -> Path:
    out = tmp_path_factory.mktemp("offline") / "cab_seat_offline"
    vib_twin("simulate", "cab_seat", "--scenario", SCENARIO, "--out", str(out))
    return out


def test_live_bag_has_every_sample_uniformly_stamped(live_bag: Path) -> None:
    meta = yaml.safe_load((live_bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    msgs = read_bag(live_bag)
    seat = imu_rows(msgs["/seat/imu"])
    steps = np.diff(seat[:, 0].astype(np.int64))
    assert np.all(steps == 1_000_000), "stamps must be exactly 1 ms apart (rate_hz 1000)"
    assert seat[0, 0] == 0
    # the scenario's length: every sample from t = 0 to its end, none missing
    expected = round(float(seat[-1, 0]) * 1e-9 * 1000) + 1
    assert len(seat) == expected
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    for topic in TOPICS:
        assert counts[topic] == len(msgs[topic]) == len(seat), topic
    assert counts["/vib_twin/config"] == 1


def test_live_bag_equals_offline_simulation(live_bag: Path, offline_bag: Path) -> None:
    live, offline = read_bag(live_bag), read_bag(offline_bag)
    # the live node steps the discrete model per sample, the offline run does the whole
    # history in modal coordinates: equal to that computation's rounding
    rounding = cab_seat_rounding(len(live["/seat/imu"]), scenario=SCENARIO)
    for topic in ("/seat/imu", "/cab/imu"):
        a, b = imu_rows(live[topic]), imu_rows(offline[topic])
        assert a.shape == b.shape
        np.testing.assert_array_equal(a[:, 0], b[:, 0])
        assert_same_numbers(a[:, 1:], b[:, 1:], topic, rounding=rounding)
    for topic in ("/cab/joint_states", "/cab/mounts"):
        a, b = joint_rows(live[topic]), joint_rows(offline[topic])
        np.testing.assert_array_equal(a[:, 0], b[:, 0])
        assert_same_numbers(a[:, 1:], b[:, 1:], topic, rounding=rounding)
    # and it is a real response: the bumps shake the seat by more than 0.5 m/s^2
    seat_z = imu_rows(live["/seat/imu"])[:, 3]
    assert np.ptp(seat_z) > 0.5


def test_msg_examples_match_live_output(live_bag: Path, repo_root: Path) -> None:
    msgs = read_bag(live_bag)
    rounding = cab_seat_rounding(len(msgs["/seat/imu"]), scenario=SCENARIO)
    for topic in TOPICS + ["/vib_twin/config"]:
        name = topic.strip("/").replace("/", "__") + ".yaml"
        example = yaml.safe_load((repo_root / "msg_examples" / "cab_seat" / name).read_text())
        if topic == "/vib_twin/config":
            live = message_to_dict(msgs[topic][0])
            assert (
                yaml.safe_load(live["data"])["system"] == yaml.safe_load(example["data"])["system"]
            )
            continue
        # the example is the message 5 s into the run (see scripts/make_msg_examples.py),
        # made offline (modal) on another machine: the same numbers to the modal rounding
        live = next(message_to_dict(m) for m in msgs[topic] if ns(_stamp_of(m)) == 5_000_000_000)
        assert _same_structure(example, live), topic
        (live_stamp, live_values), (stamp, values) = _split_stamp(live), _split_stamp(example)
        assert live_stamp == stamp, topic
        if values:  # /clock is its stamp alone
            assert_same_numbers(live_values, values, topic, rounding=rounding)


def message_to_dict(msg: Any) -> Any:
    """An mcap-decoded message as plain data (independent of vib_twin's own converter)."""
    if hasattr(msg, "__slots__"):
        return {k: message_to_dict(getattr(msg, k)) for k in msg.__slots__}
    if isinstance(msg, list | tuple):
        return [message_to_dict(v) for v in msg]
    return msg


def _stamp_of(msg: Any) -> Any:
    return msg.clock if hasattr(msg, "clock") else msg.header.stamp


def _same_structure(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return (
            isinstance(b, dict)
            and a.keys() == b.keys()
            and all(_same_structure(a[k], b[k]) for k in a)
        )
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b)
    if isinstance(a, str):
        return a == b
    return isinstance(b, int | float)


def _split_stamp(d: dict[str, Any]) -> tuple[list[float], list[float]]:
    """A message's numbers as (its stamp: header or clock, every other number): a stamp is
    exact, the others are signals compared against their own scale."""
    stamp_keys = {"header", "clock"}
    stamp = [x for k, v in d.items() if k in stamp_keys for x in _numbers(v)]
    return stamp, [x for k, v in d.items() if k not in stamp_keys for x in _numbers(v)]


def _numbers(d: Any) -> list[float]:
    if isinstance(d, dict):
        return [x for v in d.values() for x in _numbers(v)]
    if isinstance(d, list):
        return [x for v in d for x in _numbers(v)]
    return [float(d)] if isinstance(d, int | float) else []


def _bag_is_complete(bag: Path) -> dict[str, int]:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    msgs = read_bag(bag)
    assert set(msgs) <= set(counts)
    actual = {t: len(msgs.get(t, [])) for t in counts}  # a topic may have had no message yet
    assert counts == actual
    return counts


def test_ctrl_c_of_launcher_leaves_complete_bag_and_no_process(
    tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        ["bash", str(repo_root / "launch" / "cab_seat.sh"), SCENARIO, str(out)],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        cwd=repo_root,
    )
    lines = StderrLines(proc)
    lines.wait_for("recording /seat/imu", timeout=60)  # however long start-up takes
    deadline = time.monotonic() + 60  # and until samples reach the file (chunks every 0.5 s)
    while sum(f.stat().st_size for f in out.glob("*.mcap")) < 300_000:
        assert time.monotonic() < deadline, lines.text()
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole group
    t0 = time.monotonic()
    proc.wait(timeout=20)
    stderr = lines.text()
    assert proc.stdout is not None
    stdout = proc.stdout.read()
    assert time.monotonic() - t0 < 6.0, stderr
    assert proc.returncode == 130
    assert stdout.strip().splitlines()[-1] == str(out)
    counts = _bag_is_complete(out)
    assert 0 < counts["/seat/imu"] < 16000  # stopped part-way, data kept
    time.sleep(0.2)
    left = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True)
    assert left.stdout.strip() == "", f"processes left behind: {left.stdout}"


def test_launcher_stops_the_run_when_the_recorder_dies(
    tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    proc = subprocess.Popen(
        ["bash", str(repo_root / "launch" / "cab_seat.sh"), SCENARIO, str(tmp_path / "lost")],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=repo_root,
    )  # fmt: skip
    lines = StderrLines(proc)
    try:
        lines.wait_for("recording /seat/imu", timeout=60)
        os.kill(child_pid(proc.pid, "bag_recorder"), signal.SIGKILL)  # e.g. the OOM killer
        proc.wait(timeout=20)  # the 16 s scenario is not played out unrecorded
    finally:
        stop(proc)
    stderr = lines.text()
    assert proc.returncode == 137, stderr
    assert "launch: bag_recorder stopped during the run (killed by signal 9 (KILL))" in stderr
    assert "launch: bag_recorder failed (killed by signal 9 (KILL))" in stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_recorder_and_sim_exit_promptly_on_a_signal(
    sig: signal.Signals, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "rec"
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(out), *TOPICS],
        env=ros_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    sim = subprocess.Popen(
        [exe("cab_seat_sim"), "--ros-args", "-p", "wait_for_subscribers:=1"],
        env=ros_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    logs = {sim: StderrLines(sim), rec: StderrLines(rec)}
    try:
        # however long start-up takes, until samples reach the file (chunks every 0.5 s)
        logs[rec].wait_for("recording /seat/imu", timeout=60)
        deadline = time.monotonic() + 60
        while sum(f.stat().st_size for f in out.glob("*.mcap")) < 100_000:
            assert time.monotonic() < deadline, logs[rec].text()
            time.sleep(0.1)
        for proc in (sim, rec):
            proc.send_signal(sig)
            proc.wait(timeout=5)  # a node that hangs on a signal fails here (typically < 1 s)
            assert proc.returncode == 0, logs[proc].text()
    finally:  # never leave a node behind to disturb the next tests
        for proc in (sim, rec):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    counts = _bag_is_complete(out)
    assert counts["/seat/imu"] > 0  # what reached the file before the signal is all kept


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["-p", "cab_mass:=-1.0"], ["cab_mass", "-1.0", ">= 10 and <= 10000 kg"]),
        (["-p", "rate_hz:=fast"], ["rate_hz", "'fast'"]),
        (["-p", "scenario:=moon_road"], ["scenario", "moon_road", "bumps_both_sides_4p4kmh"]),
        (["-p", "mount_stiffness:=[1.0e6, 2.0e6]"], ["mount_stiffness", "2 values"]),
    ],
)
def test_sim_refuses_bad_parameters_with_one_line(
    args: list[str], fragments: list[str], refusing_node_env: dict[str, str]
) -> None:
    result = subprocess.run(
        [exe("cab_seat_sim"), "--ros-args", *args],
        env=refusing_node_env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    for fragment in fragments:
        assert fragment in lines[0]


def test_as_fast_as_possible_run_recorded_with_all_to_sqlite3_loses_nothing(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "fast"
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(out), "--all", "-s", "sqlite3"],
        env=ros_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        sim = subprocess.run(
            [
                exe("cab_seat_sim"),
                "--ros-args",
                "-p",
                "wait_for_subscribers:=1",
                "-p",
                "real_time_factor:=0.0",
                "-p",
                "duration:=3.0",
            ],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert sim.returncode == 0, sim.stderr
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=5)
    finally:  # never leave a recorder behind to disturb the next tests
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    assert rec.returncode == 0
    assert list(out.glob("*.db3")), "sqlite3 storage requested"
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        stamps = [
            reader.deserialize(raw, c.msgtype).header.stamp.nanosec
            for c, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == "/seat/imu"]
            )
        ]
    for topic in TOPICS:
        assert counts[topic] == 3001, (topic, counts)
    assert counts["/vib_twin/config"] == 1
    assert len(set(stamps)) == 1000  # every ms of each second present
