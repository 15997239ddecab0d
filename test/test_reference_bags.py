"""The small reference bags in bags/reference stay what the current model produces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from conftest import vib_twin
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

REFERENCE = "cab_seat_bumps_both_sides_400hz"
# How the reference bag was made (also in bags/README.md).
ARGS = [
    "simulate",
    "cab_seat",
    "--scenario",
    "bumps_both_sides_4p4kmh",
    "--set",
    "rate_hz=400",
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
    for topic in a:
        np.testing.assert_allclose(a[topic], b[topic], rtol=1e-12, atol=1e-12)
    meta = yaml.safe_load((ref / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
