"""A recorded bag replayed into `vibration_monitor`: its /diagnostics equal `vib-twin analyze`."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
from conftest import EPS, StderrLines, exe, stop, sum_rounding, vib_twin
from test_live_cab_seat import read_bag

from vib_twin.analysis import iso2631


def test_replay_into_the_monitor_gives_the_analysis_numbers(
    tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    bag = repo_root / "bags" / "reference" / "cab_seat_bumps_both_sides_400hz"
    diagnostics = tmp_path / "diagnostics"
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(diagnostics), "/diagnostics"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    monitor = subprocess.Popen(
        [exe("vibration_monitor"), "--ros-args", "-p", "seat_topics:=[/seat/imu]",
         "-p", "table_topics:=[none]", "-p", "idle_timeout:=1.0"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    rec_log = StderrLines(rec)
    monitor_log = StderrLines(monitor)
    try:
        # the recorder must listen before the monitor reports (its topic is volatile)
        rec_log.wait_for("recording /diagnostics", timeout=60)
        player = subprocess.run(
            [exe("bag_player"), str(bag), "--rate", "4", "--topics", "/seat/imu",
             "--wait-for-subscribers", "1", "--discovery-settle", "0"],
            env=ros_env, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert player.returncode == 0, player.stderr
        # the final report comes idle_timeout after the monitor has worked through the stream
        monitor_log.wait_for("/seat/imu: stream ended, final report sent", timeout=120)
        time.sleep(0.5)  # for the recorder to take it off the wire
    finally:
        stop(monitor)
        stop(rec)
    assert monitor.returncode == 0
    arrays = read_bag(diagnostics)["/diagnostics"]
    statuses = [s for a in arrays for s in a.status if s.hardware_id == "/seat/imu"]
    assert len(statuses) >= 2  # periodic reports while playing, then the final one
    final = {kv.key: kv.value for kv in statuses[-1].values}
    expected = json.loads(vib_twin("analyze", str(bag), "--json").stdout)
    iso = expected["seat_vertical_iso2631"]
    z = expected["topics"]["/seat/imu"]["linear_acceleration"]["z"]
    samples = expected["topics"]["/seat/imu"]["samples"]
    assert int(float(final["samples"])) == samples
    # the same functions of the same samples; at most the blocks of their sums differ (and
    # with them a root, a quotient, a product and x^4's form, EPS / 2 each)
    blocks = -(-samples // iso2631.BLOCK_SAMPLES) + 1
    rounding = sum_rounding(samples, partial_sums=blocks) + 4 * EPS
    for key in ("a_w", "mtvv", "vdv", "crest_factor", "a8"):
        assert float(final[key]) == pytest.approx(iso[key], rel=rounding), key
    assert final["verdict"] == iso["verdict"]
    assert float(final["rms_z"]) == pytest.approx(z["rms"], rel=rounding)
    power = z["total_power_0_50hz"]
    assert float(final["total_power_0_50hz_z"]) == pytest.approx(power, rel=rounding)
    # A(8) 0.727 m/s^2 > 0.5 (this 400 Hz bag): the action value is exceeded -> WARN
    assert statuses[-1].level == 1 and "action value" in statuses[-1].message
