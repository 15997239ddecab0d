"""The small reference bags in bags/reference stay what the current model produces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from conftest import assert_same_numbers, cab_seat_rounding, vib_twin
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

REFERENCE = "cab_seat_bumps_both_sides_400hz"
SCENARIO, RATE_HZ = "bumps_both_sides_4p4kmh", 400
# How the reference bag was made (also in bags/README.md).
ARGS = [
    "simulate",
    "cab_seat",
    "--scenario",
    SCENARIO,
    "--set",
    f"rate_hz={RATE_HZ}",
    "--duration",
    "8",
    "--compress",
    "--topics",
    "/seat/imu",
    "/cab/imu",
    "/vib_twin/config",
]


def accelerations(bag: Path) -> dict[str, np.ndarray]:
    out: dict[str, list[list[float]]] = {}
    (path,) = bag.glob("*.mcap")
    with path.open("rb") as f:
        for _, channel, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            if channel.topic.endswith("imu"):
                a = m.linear_acceleration
                out.setdefault(channel.topic, []).append([a.x, a.y, a.z])
    return {k: np.array(v) for k, v in out.items()}


def test_reference_bag_is_small_and_reproducible(repo_root: Path, tmp_path: Path) -> None:
    ref = repo_root / "bags" / "reference" / REFERENCE
    assert sum(p.stat().st_size for p in ref.iterdir()) < 1_000_000
    fresh = tmp_path / "fresh"
    vib_twin(*ARGS, "--out", str(fresh))
    a, b = accelerations(ref), accelerations(fresh)
    assert a.keys() == b.keys() == {"/seat/imu", "/cab/imu"}
    # made on another machine (BLAS kernel, library versions): the same model and the same
    # operations, so the same numbers but for the rounding of the modal history
    rounding = cab_seat_rounding(len(a["/seat/imu"]), scenario=SCENARIO, rate_hz=RATE_HZ)
    for topic in a:
        assert_same_numbers(b[topic], a[topic], topic, rounding=rounding)
    meta = yaml.safe_load((ref / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
