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
