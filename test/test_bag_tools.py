"""``vib-twin bag info``, ``bag reindex`` and ``export`` on offline bags, checked with ``mcap``."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import pytest
import yaml
from conftest import vib_twin
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

TOPICS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"]


def bag_cmd(*args: str) -> subprocess.CompletedProcess[str]:
    return vib_twin(*args, check=False)


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tools") / "b"
    vib_twin("simulate", "cab_seat", "--scenario", "bumps_both_sides_4p4kmh",
             "--duration", "1.5", "--out", str(out), "--compress")  # fmt: skip
    return out


def decoded(path: Path) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    with path.open("rb") as f:
        for _, ch, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            out.setdefault(ch.topic, []).append(msg)
    return out


def raw(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with path.open("rb") as f:
        for _, ch, m in make_reader(f).iter_messages():
            out.setdefault(ch.topic, []).append((m.log_time, m.data))
    return out


def test_info_reports_counts_rates_and_storage(bag: Path) -> None:
    doc = json.loads(bag_cmd("bag", "info", str(bag), "--json").stdout)
    topics = {t["topic"]: t for t in doc["topics"]}
    for topic in TOPICS:
        assert topics[topic]["count"] == 1501
        assert topics[topic]["rate_hz"] == pytest.approx(1000.0, rel=1e-9)
    assert topics["/vib_twin/config"]["rate_hz"] is None
    assert topics["/seat/imu"]["msgtype"] == "sensor_msgs/msg/Imu"
    assert doc["duration_s"] == pytest.approx(1.5) and doc["start_ns"] == 0
    assert doc["storage"] == "mcap" and doc["compression"] == "zstd (chunks)"
    assert doc["size_bytes"] == sum(p.stat().st_size for p in bag.iterdir())
    text = bag_cmd("bag", "info", str(bag)).stdout
    assert "/cab/mounts" in text and "1000.000 Hz" in text and "zstd" in text


def test_reindex_recovers_truncated_file_and_rebuilds_metadata(bag: Path, tmp_path: Path) -> None:
    work = tmp_path / "cut"
    work.mkdir()
    (src,) = bag.glob("*.mcap")
    data = src.read_bytes()
    (work / src.name).write_bytes(data[: len(data) * 2 // 3])  # no summary, cut mid-chunk
    (work / "metadata.yaml").write_text("stale: true\n")
    result = bag_cmd("bag", "reindex", str(work))
    assert result.returncode == 0, result.stderr
    assert (work / (src.name + ".damaged")).read_bytes() == data[: len(data) * 2 // 3]
    assert (work / "metadata.yaml.bak").read_text() == "stale: true\n"
    msgs = decoded(work / src.name)  # the mcap reader, by index
    full = decoded(src)
    n = len(msgs["/seat/imu"])
    assert 0 < n < 1501
    assert raw(work / src.name)["/seat/imu"] == raw(src)["/seat/imu"][:n]  # same bytes, order
    assert (
        msgs["/seat/imu"][-1].header.stamp.nanosec == full["/seat/imu"][n - 1].header.stamp.nanosec
    )
    info = yaml.safe_load((work / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts == {t: len(v) for t, v in msgs.items()}
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([work], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert dict(Counter(c.topic for c, _, _ in reader.messages())) == counts
    # the rewritten file keeps the offered QoS; the bag no longer holds its whole run: marked
    (config,) = [t for t in info["topics_with_message_count"]
                 if t["topic_metadata"]["name"] == "/vib_twin/config"]  # fmt: skip
    assert config["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    mark = info["custom_data"]["vib_twin.cut_short"]
    assert mark.startswith(f"{src.name} recovered by `vib-twin bag reindex` (it ends inside"), mark
    assert f"Cut short:         {mark}" in bag_cmd("bag", "info", str(work)).stdout


def test_reindex_of_intact_bag_only_rewrites_metadata(bag: Path, tmp_path: Path) -> None:
    work = tmp_path / "intact"
    shutil.copytree(bag, work)
    (work / "metadata.yaml").unlink()
    before = {p.name: p.read_bytes() for p in work.glob("*.mcap")}
    assert bag_cmd("bag", "reindex", str(work)).returncode == 0
    assert {p.name: p.read_bytes() for p in work.glob("*.mcap")} == before
    assert not list(work.glob("*.damaged"))
    new = yaml.safe_load((work / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    old = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert new["message_count"] == old["message_count"] == 5 * 1501 + 1
    assert new["duration"] == old["duration"]
    assert new["topics_with_message_count"] == old["topics_with_message_count"]  # QoS too
    assert new["custom_data"] is None  # nothing was lost: not cut short


def test_a_bag_marked_cut_short_says_so_in_info_analyze_and_report(
    bag: Path, tmp_path: Path
) -> None:
    work = tmp_path / "cut_short"  # past the bumps (the report's spectra need a response)
    vib_twin("simulate", "cab_seat", "--scenario", "bumps_both_sides_4p4kmh", "--duration", "8",
             "--set", "rate_hz=400", "--out", str(work))  # fmt: skip
    path = work / "metadata.yaml"
    doc = yaml.safe_load(path.read_text())
    mark = "SIGTERM at bag time 1.2 s: closed with what was written"
    doc["rosbag2_bagfile_information"]["custom_data"] = {"vib_twin.cut_short": mark}
    path.write_text(yaml.safe_dump(doc))
    assert f"\nCut short:         {mark}\n" in bag_cmd("bag", "info", str(work)).stdout
    assert json.loads(bag_cmd("bag", "info", str(work), "--json").stdout)["cut_short"] == mark
    assert json.loads(bag_cmd("bag", "info", str(bag), "--json").stdout)["cut_short"] == ""
    analyzed = bag_cmd("analyze", str(work), "--json")
    assert analyzed.returncode == 0, analyzed.stderr
    assert analyzed.stderr == f"vib-twin: bag {work} was cut short: {mark}\n"
    assert json.loads(analyzed.stdout)["cut_short"] == mark
    intact = bag_cmd("analyze", str(bag), "--json")
    assert "cut_short" not in json.loads(intact.stdout) and intact.stderr == ""
    assert bag_cmd("report", str(work), "--out", str(tmp_path / "r")).returncode == 0
    page = (tmp_path / "r" / "cut_short.html").read_text()
    assert f"This run was cut short ({mark})" in page


@pytest.mark.parametrize(
    ("setup", "fragments"),
    [
        ("missing", ["does not exist"]),
        ("empty_dir", ["no .mcap or .db3 file"]),
        ("garbage", ["not an MCAP file"]),
        ("header_only", ["nothing to recover", "x.mcap holds no complete message"]),
    ],
)
def test_reindex_errors_name_the_bag(
    bag: Path, tmp_path: Path, setup: str, fragments: list[str]
) -> None:
    work = tmp_path / "bad"
    if setup != "missing":
        work.mkdir()
    (src,) = bag.glob("*.mcap")
    if setup == "garbage":
        (work / "x.mcap").write_bytes(b"not an mcap file at all")
    if setup == "header_only":
        (work / "x.mcap").write_bytes(src.read_bytes()[:40])
    result = bag_cmd("bag", "reindex", str(work))
    assert result.returncode == 2
    assert result.stderr.startswith("vib-twin: error: ") and str(work) in result.stderr
    for fragment in fragments:
        assert fragment in result.stderr
    if setup == "header_only":  # the user's file is back where it was, unchanged
        assert (work / "x.mcap").read_bytes() == src.read_bytes()[:40]


def test_export_csv_and_parquet_match_the_messages(bag: Path, tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    (src,) = bag.glob("*.mcap")
    msgs = decoded(src)
    assert (
        bag_cmd("export", str(bag), "--format", "csv", "--out", str(tmp_path / "c")).returncode == 0
    )
    with (tmp_path / "c" / "seat__imu.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1501
    assert list(rows[0])[0] == "time [s]"
    k = 1200
    m = msgs["/seat/imu"][k]
    assert float(rows[k]["linear_acceleration.z [m/s^2]"]) == m.linear_acceleration.z
    assert float(rows[k]["angular_velocity.x [rad/s]"]) == m.angular_velocity.x
    assert float(rows[k]["time [s]"]) == pytest.approx(k * 1e-3)
    assert float(rows[k]["orientation_covariance[0]"]) == m.orientation_covariance[0]
    assert (
        bag_cmd("export", str(bag), "--format", "parquet", "--out", str(tmp_path / "p")).returncode
        == 0
    )
    table = pq.read_table(tmp_path / "p" / "cab__joint_states.parquet").to_pydict()
    js = msgs["/cab/joint_states"][k]
    for i, joint in enumerate(js.name):
        unit = ("rad", "rad/s") if joint.endswith(("roll", "pitch")) else ("m", "m/s")
        assert table[f"position.{joint} [{unit[0]}]"][k] == js.position[i]
        assert table[f"velocity.{joint} [{unit[1]}]"][k] == js.velocity[i]
    assert len(table["time [s]"]) == 1501
    bad = bag_cmd("export", str(bag), "--out", str(tmp_path / "x"), "--topics", "/nope")
    assert bad.returncode == 2 and "/nope" in bad.stderr and "/seat/imu" in bad.stderr


def test_export_never_overwrites_tables_without_force(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "tables"
    first = bag_cmd("export", str(bag), "--out", str(out), "--topics", "/seat/imu", "/cab/imu")
    assert first.returncode == 0, first.stderr
    table = out / "seat__imu.csv"
    table.write_text("a user's edits\n")  # an existing table must survive a second export
    again = bag_cmd("export", str(bag), "--out", str(out), "--topics", "/seat/imu", "/cab/imu")
    assert again.returncode == 2
    (line,) = again.stderr.strip().splitlines()
    assert "exists already (2 of the 2 tables); pass --force" in line
    assert table.read_text() == "a user's edits\n"
    forced = bag_cmd("export", str(bag), "--out", str(out), "--topics", "/seat/imu", "/cab/imu",
                     "--force")  # fmt: skip
    assert forced.returncode == 0, forced.stderr
    with table.open() as f:
        assert len(list(csv.DictReader(f))) == 1501
