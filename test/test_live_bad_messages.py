"""A running node fed bad messages over DDS: it warns at most once a second, ignores them and
keeps every valid sample (the reliability table's row on bad messages, driven through a node)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import StderrLines, exe, stop

pytestmark = pytest.mark.live

# A publisher of /seat/imu at 100 Hz: valid samples on a uniform 10 ms grid, and between them
# a NaN sample, a sample with an earlier stamp and one beyond any accelerometer's range, each
# repeating the last valid stamp so the valid stream itself stays uniform.
PUBLISHER = r"""
import math, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import Imu

valid, seconds = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("bad_imu_source")
qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
pub = node.create_publisher(Imu, "/seat/imu", qos)
deadline = time.monotonic() + 30
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.05)

def imu(ns, z):
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 10**9)
    m.header.frame_id = "seat_link"
    m.linear_acceleration.z = z
    return m

bad = 0
for k in range(valid):
    ns = 10_000_000 * k
    pub.publish(imu(ns, 9.80665 + 0.1 * math.sin(0.3 * k)))
    if k % 10 == 5:
        pub.publish(imu(ns, math.nan))
        pub.publish(imu(ns - 5_000_000, 9.8))
        pub.publish(imu(ns, 1e300))
        bad += 3
    time.sleep(seconds / valid)
time.sleep(1.0)
print(bad, flush=True)
node.destroy_node()
rclpy.shutdown()
"""


def test_a_node_fed_bad_messages_warns_at_most_once_a_second_and_keeps_the_valid_ones(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    valid, seconds = 300, 3.0
    monitor = subprocess.Popen(
        [exe("vibration_monitor"), "--ros-args", "-p", "seat_topics:=[/seat/imu]",
         "-p", "table_topics:=[none]", "-p", "idle_timeout:=1.5"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    log = StderrLines(monitor)
    started = time.monotonic()
    try:
        source = subprocess.run(
            [sys.executable, "-c", PUBLISHER, str(valid), str(seconds)],
            env=ros_env, capture_output=True, text=True, timeout=90,
        )  # fmt: skip
        assert source.returncode == 0, source.stderr
        bad = int(source.stdout.split()[-1])
        log.wait_for("/seat/imu: stream ended, final report sent", timeout=60)
        assert monitor.poll() is None  # still running after every bad message
        elapsed = time.monotonic() - started
    finally:
        stop(monitor)
    assert monitor.returncode == 0
    text = log.text()
    assert "Traceback" not in text
    assert bad == 3 * (valid // 10)
    warnings = [line for line in text.splitlines() if "/seat/imu: message ignored" in line]
    # throttled to one a second (rcutils' throttle): never one per bad message
    assert 1 <= len(warnings) <= elapsed + 1 < bad
    assert any("nan" in w for w in warnings) or any("1e+300" in w for w in warnings)
    # the final report counts exactly the valid samples: none of the bad ones got in
    assert f"final report sent ({valid} samples)" in text


def _scenarios_file(tmp_path: Path, repo_root: Path) -> Path:
    """The packaged bump geometry and one scenario whose speed no tractor reaches."""
    packaged = (repo_root / "config" / "cab_seat_scenarios.yaml").read_text(encoding="utf-8")
    geometry = "bump_geometry:" + packaged.split("\nbump_geometry:", 1)[1]
    path = tmp_path / "scenarios.yaml"
    path.write_text(
        geometry + "\nflat:\n  description: x\n  road: iso8608\n  speed: 1.0e300\n",
        encoding="utf-8",
    )
    return path


@pytest.mark.parametrize("case", ["collinear mounts", "scenarios file beyond bounds"])
def test_the_node_refuses_what_vib_twin_refuses_in_the_same_line(
    case: str, tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    """What makes no machine (mounts on one line; a scenario's speed beyond any tractor's)
    is refused by the cab node as by `vib-twin simulate`: the same line, exit 2, no run."""
    if case == "collinear mounts":
        ros = ["-p", "mount_y:=[0.0, 0.0, 0.0, 0.0]"]
        cli = ["--set", "mount_y=[0.0, 0.0, 0.0, 0.0]", "--scenario", "bumps_both_sides_4p4kmh"]
        fragment = "collinear"
    else:
        scenarios = _scenarios_file(tmp_path, repo_root)
        ros = ["-p", f"scenarios_file:={scenarios}", "-p", "scenario:=flat"]
        cli = ["--set", f"scenarios_file={scenarios}", "--scenario", "flat"]
        fragment = "scenario 'flat': speed = 1e+300 is invalid"
    node = subprocess.run(
        [exe("cab_seat_sim"), "--ros-args", *ros],
        env=ros_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    offline = subprocess.run(
        [exe("vib-twin"), "simulate", "cab_seat", *cli, "--out", str(tmp_path / "bag")],
        env=ros_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert node.returncode == 2 and offline.returncode == 2, (node.stderr, offline.stderr)
    assert fragment in node.stderr and "Traceback" not in node.stderr
    lines = node.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0].removeprefix("error: ") == offline.stderr.strip().removeprefix(
        "vib-twin: error: "
    )
    assert not (tmp_path / "bag").exists()


def test_bytes_that_do_not_decode_never_reach_or_stop_a_node(
    tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    """A bag whose /seat/imu holds three messages cut to 12 bytes, played into the monitor:
    the middleware cannot deserialize them and drops them (the node never sees them, so it
    cannot warn), and the monitor runs on and counts every other sample."""
    from rosbags.rosbag2 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    source = repo_root / "bags" / "reference" / "cab_seat_bumps_both_sides_400hz"
    bad = tmp_path / "bad"
    store = get_typestore(Stores.ROS2_JAZZY)
    total = 0
    with Reader(source) as reader, Writer(bad, version=9) as writer:
        out = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store)
               for c in reader.connections}  # fmt: skip
        for connection, t, raw in reader.messages():
            if connection.topic == "/seat/imu":
                total += 1
                if total in (50, 51, 52):
                    raw = raw[:12]
            writer.write(out[connection.id], t, raw)
    monitor = subprocess.Popen(
        [exe("vibration_monitor"), "--ros-args", "-p", "seat_topics:=[/seat/imu]",
         "-p", "table_topics:=[none]", "-p", "idle_timeout:=1.0"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    log = StderrLines(monitor)
    try:
        player = subprocess.run(
            [exe("bag_player"), str(bad), "--rate", "4", "--topics", "/seat/imu",
             "--wait-for-subscribers", "1", "--discovery-settle", "0"],
            env=ros_env, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert player.returncode == 0, player.stderr  # the player sends bytes, as recorded
        log.wait_for("/seat/imu: stream ended, final report sent", timeout=60)
        assert monitor.poll() is None
    finally:
        stop(monitor)
    assert monitor.returncode == 0
    assert "Traceback" not in log.text()
    assert f"final report sent ({total - 3} samples)" in log.text()
