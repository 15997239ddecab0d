"""Field data into the cab twin over ROS: mount accelerometers replayed from a bag.

The paper validated its model by feeding measured mount accelerations into it. Here a
synthetic "field" bag of four mount IMUs is replayed with `bag_player` into `cab_seat_sim
-p base_excitation:=mount_imu`, recorded, and compared with the offline CSV route of the
same accelerations (`vib-twin simulate --excitation-file`).
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_same_numbers, cab_seat_rounding, exe, stop, vib_twin
from test_live_cab_seat import imu_rows, ns, read_bag

from vib_twin.bag.writer import BagWriter
from vib_twin.models.cab_seat import STANDARD_GRAVITY
from vib_twin.ros_interface import ImuColumns

RATE = 1000.0
DURATION = 6.0  # s: the file route needs >= 1 / 0.2 Hz
MOUNTS = [f"/cab/mount_{i}/imu" for i in range(1, 5)]
OUTPUTS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"]


def field_accelerations() -> np.ndarray:
    """Vertical base acceleration (m/s^2) per mount: engine/drivetrain-like tones with a
    different phase at each mount, plus the accelerometer bias a real record has."""
    t = np.arange(int(DURATION * RATE)) / RATE
    rng = np.random.default_rng(11)
    acc = np.zeros((t.size, 4))
    for f, amp in ((2.5, 0.6), (4.3, 0.4), (11.0, 0.3), (23.0, 0.25), (37.0, 0.2)):
        acc += amp * np.sin(2 * math.pi * f * t[:, None] + rng.uniform(0, 2 * math.pi, 4))
    return acc + np.array([0.02, -0.015, 0.01, 0.03])


@pytest.fixture(scope="module")
def field_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("field") / "mounts"
    from rclpy.serialization import serialize_message

    acc = field_accelerations()
    start = 1_700_000_000_000_000_000  # a wall-clock stamp, as a field logger writes
    with BagWriter(bag) as writer:
        for topic in MOUNTS:
            writer.add_topic(topic, "sensor_msgs/msg/Imu")
        for k in range(acc.shape[0]):
            ns = start + k * 1_000_000
            for i, topic in enumerate(MOUNTS):
                msg = ImuColumns(
                    np.array([ns]), f"mount_{i + 1}_link", np.array([[0.0, 0.0, 0.0, 1.0]]),
                    np.zeros((1, 3)), np.array([[0.0, 0.0, STANDARD_GRAVITY + acc[k, i]]]),
                    (1e-6, 1e-6, 1e-4),
                ).message(0)  # fmt: skip
                writer.write(topic, ns, serialize_message(msg))
    return bag


def _csv_of(bag: Path, path: Path) -> None:
    """The CSV route's input: the same accelerations as the twin computes them (z - g)."""
    msgs = read_bag(bag)
    rows = [imu_rows(msgs[t]) for t in MOUNTS]
    lines = ["t,a1,a2,a3,a4"]
    for k in range(rows[0].shape[0]):
        values = [repr(float(r[k, 3]) - STANDARD_GRAVITY) for r in rows]
        lines.append(f"{k / RATE!r}," + ",".join(values))
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def replayed(
    field_bag: Path, tmp_path_factory: pytest.TempPathFactory, ros_env: dict[str, str]
) -> Path:
    out = tmp_path_factory.mktemp("replayed") / "twin"
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(out), *OUTPUTS], env=ros_env, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    sim = subprocess.Popen(
        [exe("cab_seat_sim"), "--ros-args", "-p", "base_excitation:=mount_imu",
         "-p", "wait_for_subscribers:=1", "-p", "idle_timeout:=1.5"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        player = subprocess.run(
            [exe("bag_player"), str(field_bag), "--wait-for-subscribers", "1",
             "--discovery-settle", "0"],
            env=ros_env, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert player.returncode == 0, player.stderr
        sim.wait(timeout=30)
        assert sim.returncode == 0, sim.stderr.read() if sim.stderr else ""
    finally:
        stop(sim, rec)
    return out


def test_replayed_field_data_equals_the_offline_csv_route(
    field_bag: Path, replayed: Path, tmp_path: Path
) -> None:
    csv = tmp_path / "mounts.csv"
    _csv_of(field_bag, csv)
    offline = tmp_path / "offline"
    vib_twin("simulate", "cab_seat", "--excitation-file", str(csv), "--set",
             "drift_removal=causal", "--out", str(offline))  # fmt: skip
    live, off = read_bag(replayed), read_bag(offline)
    # the same causal integration of the same accelerations in both; the model stepped per
    # sample or as a whole history in modal coordinates: equal to that rounding
    rounding = cab_seat_rounding(int(DURATION * RATE), base_excitation="mount_imu")
    for topic in ("/seat/imu", "/cab/imu"):
        a, b = imu_rows(live[topic]), imu_rows(off[topic])
        assert a.shape == b.shape == (int(DURATION * RATE), b.shape[1]), topic
        # stamped like the field data (its clock), k / rate apart
        stamps = [ns(m.header.stamp) for m in live[topic]]
        assert stamps[0] == 1_700_000_000_000_000_000 and set(np.diff(stamps)) == {1_000_000}
        assert_same_numbers(a[:, 1:], b[:, 1:], topic, rounding=rounding)


def test_causal_and_zero_phase_drift_removal_agree_on_the_seat(
    field_bag: Path, replayed: Path, tmp_path: Path
) -> None:
    # The live route can only look back (causal high-pass); the file route is zero-phase.
    # Above the 0.2 Hz cut-off both pass the motion, so the seat responds the same but for
    # the start transient of the causal filter. The waveforms differ by the high-pass phase
    # lead at the 2.5 Hz tone (~0.11 rad at 12.5 x the cut-off): measured 5.4 % r.m.s.
    csv = tmp_path / "mounts.csv"
    _csv_of(field_bag, csv)
    offline = tmp_path / "zero_phase"
    vib_twin("simulate", "cab_seat", "--excitation-file", str(csv), "--out", str(offline))
    live = imu_rows(read_bag(replayed)["/seat/imu"])[:, 3]
    zero = imu_rows(read_bag(offline)["/seat/imu"])[:, 3]
    late = slice(int(3 * RATE), None)  # after the causal filter's start transient
    rms_live, rms_zero = np.std(live[late]), np.std(zero[late])
    assert abs(rms_live / rms_zero - 1) < 0.02
    assert np.sqrt(np.mean((live[late] - zero[late]) ** 2)) < 0.08 * rms_zero
