"""``bag_player`` over DDS: replayed into ``bag_recorder`` and read back with ``mcap``.

Every message arrives with the recorded bytes, /clock follows the bag time monotonically
(also looping and from an offset), rate, topic selection, remapping, pause/resume through
``~/pause``, signals, and one-line errors for bad input.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import exe, vib_twin
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

SCENARIO = "bumps_both_sides_4p4kmh"
DATA_TOPICS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts"]
BAG_TOPICS = [*DATA_TOPICS, "/clock", "/vib_twin/config"]
SPAN_NS = 2_000_000_000  # the bag: 2 s, samples every 1 ms from t = 0
TYPES = {
    "/seat/imu": "sensor_msgs/msg/Imu",
    "/cab/imu": "sensor_msgs/msg/Imu",
    "/cab/joint_states": "sensor_msgs/msg/JointState",
    "/cab/mounts": "sensor_msgs/msg/JointState",
    "/vib_twin/config": "std_msgs/msg/String",
    "/clock": "rosgraph_msgs/msg/Clock",
}


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("play") / "source"
    vib_twin("simulate", "cab_seat", "--scenario", SCENARIO, "--duration", "2", "--out", str(out))
    return out


class Record:
    """One bag read with the mcap reader: per topic raw bytes, receive times, messages."""

    def __init__(self, bag: Path) -> None:
        files = sorted(bag.glob("*.mcap"))
        assert len(files) == 1, files
        self.raw: dict[str, list[bytes]] = defaultdict(list)
        self.log_ns: dict[str, list[int]] = defaultdict(list)
        self.msgs: dict[str, list[Any]] = defaultdict(list)
        with files[0].open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages():
                self.raw[channel.topic].append(bytes(message.data))
                self.log_ns[channel.topic].append(int(message.log_time))
                self.msgs[channel.topic].append(decoded)

    def clock_ns(self) -> np.ndarray:
        return np.array([ns(m.clock) for m in self.msgs["/clock"]], dtype=np.int64)


def ns(t: Any) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def popen(args: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def finish(proc: subprocess.Popen[str], sig: signal.Signals | None = None) -> tuple[int, str]:
    """(exit status, stderr), after ``sig`` if given; kills it if it does not stop."""
    try:
        if sig is not None and proc.poll() is None:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=15)
        return proc.returncode, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def kill_all(*procs: subprocess.Popen[str]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def assert_monotonic(clock: np.ndarray) -> None:
    assert clock.size > 10
    assert np.all(np.diff(clock) >= 0), "clock went backwards"
    assert clock[-1] > clock[0]


def test_plays_every_message_with_recorded_bytes_and_clock_at_rate_2(
    bag: Path, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "replayed"
    rec = popen([exe("bag_recorder"), "-o", str(out), *BAG_TOPICS], ros_env)
    try:
        player = subprocess.run(
            [
                exe("bag_player"),
                str(bag),
                "--wait-for-subscribers",
                "1",
                "--rate",
                "2",
                "--discovery-settle",
                "0",
            ],  # fmt: skip
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert player.returncode == 0, player.stderr
        assert "recorded /clock is not replayed" in player.stderr
        status, err = finish(rec, signal.SIGINT)
        assert status == 0, err
    finally:
        kill_all(rec)
    source, replayed = Record(bag), Record(out)
    for topic in DATA_TOPICS + ["/vib_twin/config"]:
        assert len(replayed.raw[topic]) == len(source.raw[topic]), topic
        assert replayed.raw[topic] == source.raw[topic], f"{topic}: bytes differ"
    seat = [ns(m.header.stamp) for m in replayed.msgs["/seat/imu"]]
    assert seat == [ns(m.header.stamp) for m in source.msgs["/seat/imu"]]
    # the player's own /clock: every tick of the bag's time, 0 .. 2 s
    clock = replayed.clock_ns()
    assert_monotonic(clock)
    assert clock[0] == 0 and clock[-1] == SPAN_NS
    assert np.max(np.diff(clock)) <= 10_000_000  # never more than a 100 Hz tick apart
    # rate 2: the 2 s of bag time arrive in about 1 s (receive times at the subscriber)
    received = replayed.log_ns["/seat/imu"]
    assert 0.7 < (received[-1] - received[0]) * 1e-9 < 1.8


def test_loop_from_offset_with_selected_remapped_topics_and_ctrl_c(
    bag: Path, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "looped"
    topics = ["/replay/seat_imu", "/cab/imu", "/clock", "/seat/imu", "/cab/mounts"]
    rec = popen([exe("bag_recorder"), "-o", str(out), *topics], ros_env)
    player = popen(
        [exe("bag_player"), str(bag), "--loop", "--start-offset", "1", "--rate", "4"]
        + ["--topics", "/seat/imu", "/cab/imu", "/clock", "--wait-for-subscribers", "1"]
        + ["--discovery-settle", "0"]
        + ["--remap", "/seat/imu:=/replay/seat_imu", "/cab/joint_states:=/unused"],
        ros_env,
    )
    try:
        assert player.stderr is not None
        for line in player.stderr:  # wait for the start, then ~3 repetitions of 0.25 s
            if "playing" in line:
                break
        time.sleep(0.9)
        # a looping player ends only on the signal; a hang is killed after 15 s and fails
        status, err = finish(player, signal.SIGINT)
        assert status == 0, err
        assert "SIGINT: stopped" in err
        status, err = finish(rec, signal.SIGINT)
        assert status == 0, err
        assert "never saw ['/cab/mounts', '/seat/imu']" in err  # not selected / remapped
    finally:
        kill_all(player, rec)
    replayed = Record(out)
    stamps = np.array([ns(m.header.stamp) for m in replayed.msgs["/replay/seat_imu"]])
    assert stamps[0] == 1_000_000_000 and stamps.min() == 1_000_000_000  # from the offset
    assert stamps.size > 1001 + 100  # more than one repetition (1001 samples from 1 s)
    assert np.count_nonzero(stamps == 1_000_000_000) >= 2
    assert abs(len(replayed.msgs["/cab/imu"]) - stamps.size) <= 1  # stopped mid-instant
    clock = replayed.clock_ns()
    assert_monotonic(clock)
    assert clock[0] == 1_000_000_000
    repetitions = (clock[-1] - 1_000_000_000) / 1_000_000_000
    assert repetitions > 1.1, "the clock must go on past the bag's end when looping"
    # each repetition is offset by the played span (1 s): bag time + k * 1 s
    assert np.max(np.diff(clock)) <= 10_000_000


COUNTER = r"""
import json, signal, sys
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from vib_twin.ros_interface import message_class

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
stopped = []
signal.signal(signal.SIGINT, lambda *_: stopped.append(True))
node = rclpy.create_node("early_subscriber")
# reliable, and a history deeper than any topic of the bag: the reader's queue loses nothing
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                 reliability=ReliabilityPolicy.RELIABLE)
counts = {}
for topic, msgtype in json.loads(sys.argv[1]).items():
    counts[topic] = 0
    def count(_, topic=topic):
        counts[topic] += 1
    node.create_subscription(message_class(msgtype), topic, count, qos, raw=True)
executor = SingleThreadedExecutor()
executor.add_node(node)
print("ready", flush=True)
while not stopped:
    executor.spin_once(timeout_sec=0.1)
while True:  # what is queued still: a queued message ends a wait at once
    before = sum(counts.values())
    executor.spin_once(timeout_sec=0.5)
    if sum(counts.values()) == before:
        break
print(json.dumps(counts), flush=True)
"""


def test_a_subscriber_running_before_the_player_receives_every_message(
    bag: Path, ros_env: dict[str, str]
) -> None:
    source = Record(bag)
    topics = {t: TYPES[t] for t in [*DATA_TOPICS, "/vib_twin/config", "/clock"]}
    counter = popen([sys.executable, "-c", COUNTER, json.dumps(topics)], ros_env)
    try:
        assert counter.stdout is not None
        assert counter.stdout.readline().strip() == "ready", finish(counter)
        # no --wait-for-subscribers: the default discovery wait alone
        player = subprocess.run(
            [exe("bag_player"), str(bag)], env=ros_env, capture_output=True, text=True, timeout=60
        )
        assert player.returncode == 0, player.stderr
        counter.send_signal(signal.SIGINT)
        out, err = counter.communicate(timeout=30)
        assert counter.returncode == 0, err
    finally:
        kill_all(counter)
    # what it waited for, in one line: each publisher matched the one subscriber found
    waited = [line for line in player.stderr.splitlines() if "before play:" in line]
    assert len(waited) == 1, player.stderr
    assert "s of discovery (--discovery-settle 3.5)" in waited[0]
    assert f"every subscriber found was matched: 1 on {', '.join(sorted(topics))}" in waited[0]
    received = json.loads(out.strip().splitlines()[-1])
    expected = {t: len(source.raw[t]) for t in topics if t != "/clock"}
    # the player's /clock: one tick at every distinct message time and every 10 ms tick
    stamps = {ns for t in expected for ns in source.log_ns[t]}
    stamps |= set(range(0, SPAN_NS + 1, 10_000_000))
    expected["/clock"] = len(stamps)
    assert received == expected


IN_FLIGHT = 0.3  # s
PAUSE_CLIENT = r"""
import json, sys, time
import rclpy
from sensor_msgs.msg import Imu
from std_srvs.srv import SetBool
from vib_twin.ros_interface import SENSOR_QOS

rclpy.init()
node = rclpy.create_node("pause_client")
latest = [-1]  # the bag time of the last /seat/imu sample seen
node.create_subscription(Imu, "/seat/imu", lambda m: latest.__setitem__(
    0, m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec), SENSOR_QOS)
client = node.create_client(SetBool, "/bag_player/pause")
assert client.wait_for_service(timeout_sec=20)

def call(value):
    sent = time.time()
    future = client.call_async(SetBool.Request(data=value))
    rclpy.spin_until_future_complete(node, future, timeout_sec=5)
    r = future.result()
    return {"success": r.success, "message": r.message, "stamp": latest[0], "sent": sent,
            "answered": time.time()}

while latest[0] < 500_000_000:
    rclpy.spin_once(node, timeout_sec=0.05)
out = [call(True), call(True)]
end = time.monotonic() + 1.0
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
out.append(call(False))
print(json.dumps(out))
"""


def test_pause_service_holds_stream_and_clock_then_resumes_complete(
    bag: Path, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "paused"
    rec = popen([exe("bag_recorder"), "-o", str(out), "/seat/imu", "/clock"], ros_env)
    client = popen([sys.executable, "-c", PAUSE_CLIENT], ros_env)
    player = popen(
        # two subscribers: the recorder and the client (pauses 0.5 s into the bag)
        [
            exe("bag_player"),
            str(bag),
            "--topics",
            "/seat/imu",
            "--wait-for-subscribers",
            "2",
            "--discovery-settle",
            "0",
        ],  # fmt: skip
        ros_env,
    )
    try:
        status, err = finish(player)
        assert status == 0, err
        stdout, stderr = client.communicate(timeout=30)
        assert client.returncode == 0, stderr
        answers = json.loads(stdout.strip().splitlines()[-1])
        status, err = finish(rec, signal.SIGINT)
        assert status == 0, err
    finally:
        kill_all(player, client, rec)
    paused, again, resumed = answers
    assert paused["success"] and paused["message"] == "paused"
    assert not again["success"] and again["message"] == "already paused"
    assert resumed["success"] and resumed["message"].startswith("resumed after")
    assert 500_000_000 <= paused["stamp"] < SPAN_NS  # paused mid-stream
    replayed = Record(out)
    assert len(replayed.msgs["/seat/imu"]) == 2001  # complete after the pause
    # wall clock, as the receive times: from the pause's answer to the resume's request
    start, end = paused["answered"], resumed["sent"]
    held = end - start
    assert held > 0.9
    for topic in ("/seat/imu", "/clock"):  # nothing arrived while paused
        received = np.array(replayed.log_ns[topic]) * 1e-9
        # (what was in flight when the pause answered may land a little later on a busy host)
        late = received[(received > start + IN_FLIGHT) & (received < end)]
        assert late.size == 0, f"{topic}: arrived {late - start} s into the pause"
        assert np.diff(received).max() > held - IN_FLIGHT, topic
    clock = replayed.clock_ns()
    assert_monotonic(clock)
    assert clock[0] == 0 and clock[-1] == SPAN_NS
    assert np.max(np.diff(clock)) <= 10_000_000  # the clock stood still, it did not jump


def test_latched_config_reaches_a_late_joiner_and_sigterm_stops_the_player(
    bag: Path, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "late"
    player = popen([exe("bag_player"), str(bag), "--rate", "0.2"], ros_env)  # 10 s
    rec = None
    try:
        assert player.stderr is not None
        for line in player.stderr:
            if "playing" in line:
                break
        time.sleep(0.2)  # /vib_twin/config (t = 0) is out before the recorder starts
        rec = popen([exe("bag_recorder"), "-o", str(out), "/vib_twin/config"], ros_env)
        assert rec.stderr is not None
        for line in rec.stderr:
            if "recording /vib_twin/config" in line:
                break
        time.sleep(0.3)
        assert player.poll() is None, "still playing"
        status, err = finish(player, signal.SIGTERM)  # a hang: killed after 15 s, fails
        assert status == 0, err
        assert "SIGTERM: stopped" in err
        status, err = finish(rec, signal.SIGINT)
        assert status == 0, err
    finally:
        kill_all(player, *([rec] if rec else []))
    assert Record(out).raw["/vib_twin/config"] == Record(bag).raw["/vib_twin/config"]


def test_qos_follows_the_recorded_offered_profiles_and_is_volatile_without_them() -> None:
    from rclpy.qos import DurabilityPolicy
    from rosbags.interfaces import (
        Connection,
        ConnectionExtRosbag2,
        MessageDefinition,
        MessageDefinitionFormat,
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    from vib_twin.nodes.bag_player import playback_qos

    def connection(topic: str, durabilities: list[QosDurability]) -> Connection:
        never = QosTime(sec=0, nsec=0)
        offered = [
            Qos(
                QosHistory.KEEP_LAST,
                1,
                QosReliability.RELIABLE,
                d,
                never,
                never,
                QosLiveliness.AUTOMATIC,
                never,
                False,
            )
            for d in durabilities
        ]
        ext = ConnectionExtRosbag2("cdr", offered)
        msgdef = MessageDefinition(MessageDefinitionFormat.NONE, "")
        return Connection(1, topic, "std_msgs/msg/String", msgdef, "", 0, ext, None)

    tl, vol = QosDurability.TRANSIENT_LOCAL, QosDurability.VOLATILE
    latched, volatile = DurabilityPolicy.TRANSIENT_LOCAL, DurabilityPolicy.VOLATILE
    assert playback_qos(connection("/map", [tl])).durability == latched
    assert playback_qos(connection("/map", [tl])).depth == 1
    assert playback_qos(connection("/vib_twin/config", [vol])).durability == volatile
    assert playback_qos(connection("/mixed", [tl, vol])).durability == volatile
    # an older bag, recorded without profiles: the default (volatile), as rosbag2 plays it,
    # whatever the topic's name
    for topic in ("/vib_twin/config", "/xy_stage/trajectory", "/seat/imu"):
        sensor = playback_qos(connection(topic, []))
        assert sensor.durability == volatile and sensor.depth == 1000, topic


def _miscount(bag: Path) -> None:
    path = bag / "metadata.yaml"
    doc = yaml.safe_load(path.read_text())
    for t in doc["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if t["topic_metadata"]["name"] == "/seat/imu":
            t["message_count"] = 700  # as a recorder killed mid-run left it
    path.write_text(yaml.safe_dump(doc))


def _forget_a_file(bag: Path) -> None:
    (file,) = bag.glob("*.mcap")
    shutil.copy(file, bag / "source_1.mcap")  # a later split file the metadata never got


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [
        (
            _miscount,
            "metadata.yaml is stale: it counts 700 /seat/imu messages, the files hold 2001",
        ),
        (_forget_a_file, "metadata.yaml is stale: it does not list source_1.mcap"),
    ],
)
def test_stale_metadata_is_refused_as_analyze_refuses_it(
    damage: Any, fragment: str, bag: Path, tmp_path: Path, refusing_node_env: dict[str, str]
) -> None:
    stale = tmp_path / "source"
    shutil.copytree(bag, stale)
    damage(stale)
    analyzed = vib_twin("analyze", str(stale), check=False)
    assert analyzed.returncode == 2 and fragment in analyzed.stderr, analyzed.stderr
    result = subprocess.run(
        [exe("bag_player"), str(stale), "--discovery-settle", "0"],
        env=refusing_node_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    # the same line as analyze's, after the node's "error: "
    assert lines[0] == "error: " + analyzed.stderr.strip().removeprefix("vib-twin: error: ")


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["{missing}"], ["bag", "does not exist"]),
        (["{bag}", "--rate", "0"], ["--rate", "'0'", "> 0"]),
        (["{bag}", "--rate", "fast"], ["--rate", "'fast'", "> 0"]),
        (["{bag}", "--topics", "/nope"], ["--topics", "/nope", "/seat/imu", "/cab/mounts"]),
        (["{bag}", "--remap", "/seat/imu=/x"], ["--remap", "/seat/imu=/x", "OLD:=NEW"]),
        (["{bag}", "--remap", "/nope:=/x"], ["--remap", "/nope", "/seat/imu"]),
        (["{bag}", "--start-offset", "5"], ["--start-offset", "5", "2 s long"]),
        ([], ["bag", "required"]),
        (["{bag}", "--clock-rate", "-5"], ["--clock-rate", "'-5'", "> 0"]),
        (
            ["{bag}", "--wait-for-subscribers", "1", "--wait-timeout", "0.3"],
            ["wait_for_subscribers = 1", "0.3 s", "/seat/imu", "/clock"],
        ),
    ],
)
def test_bad_input_gives_one_line_and_status_2(
    args: list[str],
    fragments: list[str],
    bag: Path,
    tmp_path: Path,
    refusing_node_env: dict[str, str],
) -> None:
    """Refused before the player plays (the last case waits, alone in its private domain, for
    subscribers that never come: load only delays it), so not a live test."""
    argv = [a.format(bag=bag, missing=tmp_path / "no_such_bag") for a in args]
    result = subprocess.run(
        [exe("bag_player"), *argv], env=refusing_node_env, capture_output=True, text=True,
        timeout=30,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
