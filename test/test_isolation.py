"""A private ROS domain per run: the chooser, and two experiments at once that never meet.

Bags are read with the independent ``mcap`` reader.
"""

from __future__ import annotations

import json
import os
import random
import socket
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
import yaml
from conftest import StderrLines, stop
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from vib_twin import ros_domain
from vib_twin.ros_domain import (
    RosDomainError,
    RunDomain,
    domain_ports,
    domains_in_use,
    reserve_free_domain,
    reserved_domains,
    run_domain,
)

# --- the chooser -----------------------------------------------------------------------


def _free_domains() -> list[int]:
    free = sorted(set(range(1, 102)) - domains_in_use(range(1, 102)))
    random.Random(os.getpid()).shuffle(free)
    return free


def _bind_free_domain_port(offset: int = 10) -> tuple[int, socket.socket]:
    """A UDP socket on a port of a domain nothing uses (participant 0's unicast port)."""
    for domain in _free_domains():
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(("", domain_ports(domain)[offset]))
        except OSError:
            sock.close()
            continue
        return domain, sock
    raise AssertionError("no free ROS domain on this host to bind a port of")


@pytest.mark.parametrize("proc_readable", [True, False], ids=["proc_net_udp", "bind_probe"])
def test_a_bound_port_of_a_domain_makes_it_in_use(
    proc_readable: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not proc_readable:  # a system without /proc/net/udp: bind attempts decide
        monkeypatch.setattr(ros_domain, "UDP_TABLES", (tmp_path / "no_such_table",))
    domain, sock = _bind_free_domain_port()
    other = next(d for d in _free_domains() if d != domain)
    with sock:
        assert domains_in_use([domain, other]) == {domain}
        assert reserve_free_domain(lock_dir=tmp_path / "a", choice=[domain, other]) == other
        with pytest.raises(RosDomainError, match=rf"every ROS domain {domain}-{domain} is in"):
            reserve_free_domain(lock_dir=tmp_path / "b", choice=[domain])
    # the socket closed: the domain is free again
    assert domain not in domains_in_use([domain])
    assert reserve_free_domain(lock_dir=tmp_path / "c", choice=[domain]) == domain


def test_every_rtps_port_of_a_domain_counts_and_no_other() -> None:
    # the well-known ports: multicast discovery 7400 + 250 d, participant p's unicast
    # 7410 + 250 d + 2 p; domain 1's range ends where domain 2's begins
    assert domain_ports(1) == range(7650, 7900)
    assert ros_domain.domain_of_port(7650 + 10 + 2 * 3) == 1
    assert ros_domain.domain_of_port(7649) == 0
    assert ros_domain.domain_of_port(7399) is None


def test_a_given_ros_domain_id_is_kept_as_is(tmp_path: Path) -> None:
    domain, sock = _bind_free_domain_port()
    with sock:  # in use: a given ID still wins
        given = run_domain({"ROS_DOMAIN_ID": str(domain)}, lock_dir=tmp_path)
        assert given == RunDomain(domain, given=True)
    assert run_domain({"ROS_DOMAIN_ID": "0"}, lock_dir=tmp_path) == RunDomain(0, given=True)
    assert run_domain({"ROS_DOMAIN_ID": "232"}, lock_dir=tmp_path).domain_id == 232
    chosen = run_domain({"ROS_DOMAIN_ID": ""}, lock_dir=tmp_path)  # empty: unset to rmw too
    assert not chosen.given and 1 <= chosen.domain_id <= 101


@pytest.mark.parametrize("bad", ["abc", "233", "-1", "4.5"])
def test_a_bad_ros_domain_id_names_the_variable_the_value_and_the_range(bad: str) -> None:
    with pytest.raises(RosDomainError) as error:
        run_domain({"ROS_DOMAIN_ID": bad})
    assert f"ROS_DOMAIN_ID={bad!r}" in str(error.value)
    assert "0-232" in str(error.value)


def test_a_launch_script_refuses_a_bad_ros_domain_id_in_one_line(
    ros_env: dict[str, str], repo_root: Path
) -> None:
    result = subprocess.run(
        ["bash", str(repo_root / "launch" / "cab_seat.sh")],
        env={**ros_env, "ROS_DOMAIN_ID": "robot"},
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        "error: ROS_DOMAIN_ID='robot' is not a ROS domain ID: valid are the integers 0-232 "
        "(0-101 are safe on Linux), or unset for a free private domain"
    ]
    assert result.stdout == ""


def test_the_launch_scripts_use_a_given_ros_domain_id(
    ros_env: dict[str, str], repo_root: Path
) -> None:
    result = subprocess.run(
        ["bash", "-c", f"source {repo_root / 'launch' / 'common.sh'}; echo $ROS_DOMAIN_ID"],
        env={**ros_env, "ROS_DOMAIN_ID": "17"},
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout == "17\n"
    assert result.stderr == "launch: ROS domain 17 (from ROS_DOMAIN_ID)\n"


CHOOSER = """
import os, random, sys, time
from pathlib import Path
from vib_twin.ros_domain import reserve_free_domain
lock_dir, owner, go = Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
while not go.exists():
    time.sleep(0.001)
print(reserve_free_domain(owner, lock_dir, random.Random(0), range(1, 102)))
"""


def test_choosers_started_at_the_same_moment_get_different_domains(tmp_path: Path) -> None:
    go = tmp_path / "go"
    locks = tmp_path / "locks"
    # the same seed: every chooser's first pick is the same domain
    argv = [sys.executable, "-c", CHOOSER, str(locks), str(os.getpid()), str(go)]
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, text=True) for _ in range(6)]
    go.touch()
    chosen = [int(p.communicate(timeout=30)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert len(set(chosen)) == len(chosen), chosen
    assert reserved_domains(locks) == set(chosen)  # held for their owner, this process


def test_a_reservation_lasts_as_long_as_its_owner(tmp_path: Path) -> None:
    owner = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                             stdin=subprocess.PIPE)  # fmt: skip
    try:
        domain = reserve_free_domain(owner.pid, tmp_path)
        assert reserved_domains(tmp_path) == {domain}
        with pytest.raises(RosDomainError, match="reserved in"):
            reserve_free_domain(lock_dir=tmp_path, choice=[domain])
        ros_domain.release_domain(domain, lock_dir=tmp_path)  # not ours to release
        assert reserved_domains(tmp_path) == {domain}
    finally:
        stop(owner)
    assert reserved_domains(tmp_path) == set()  # its owner ended: free again
    assert reserve_free_domain(lock_dir=tmp_path, choice=[domain]) == domain
    # now reserved for this process; released before it ends: free again at once
    assert reserved_domains(tmp_path) == {domain}
    ros_domain.release_domain(domain, lock_dir=tmp_path)
    assert reserved_domains(tmp_path) == set()
    # a lock naming a live pid that started at another time: that pid was reused
    (tmp_path / "5.lock").write_text(f"{os.getpid()} 1\n")
    assert 5 not in reserved_domains(tmp_path)


def test_the_test_session_holds_its_domain(ros_env: dict[str, str]) -> None:
    assert int(ros_env["ROS_DOMAIN_ID"]) in reserved_domains()


# --- two experiments at once -----------------------------------------------------------

CAB_TOPICS = {
    "/seat/imu": "sensor_msgs/msg/Imu",
    "/cab/imu": "sensor_msgs/msg/Imu",
    "/cab/joint_states": "sensor_msgs/msg/JointState",
    "/cab/mounts": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}
TABLE_TOPICS = {
    "/table/imu": "sensor_msgs/msg/Imu",
    "/table/joint_states": "sensor_msgs/msg/JointState",
    "/xy_stage/joint_states": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}
RATE_HZ = 200.0  # light on the machine: nothing lost to load, so counts are exact
CAB_S, TABLE_S = 2.0, 2.5  # different lengths: the other run's messages would show
STAGE_HZ = 1000.0  # stage_trajectory's own rate (config/isolation_table.yaml)
# Each sim starts once every data topic has 2 subscribers: its recorder and the probe, so
# the probe is known to look while both runs publish.
SIM_ARGS = f"-p rate_hz:={RATE_HZ} -p wait_for_subscribers:=2 -p wait_timeout:=60.0"

PROBE = """
import json, sys, time
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from vib_twin.ros_interface import message_class
runs = json.loads(sys.argv[1])  # {domain: {topic: type}}
nodes, executors = {}, {}
clocks = {domain: 0 for domain in runs}
def count_clock(domain):
    def on_message(msg):
        clocks[domain] += 1
    return on_message
for domain, topics in runs.items():
    context = Context()
    rclpy.init(context=context, domain_id=int(domain))
    node = Node(f"isolation_probe_{domain}", context=context)
    for topic, msgtype in topics.items():  # best effort: the runs never wait for us
        callback = count_clock(domain) if topic == "/clock" else (lambda msg: None)
        node.create_subscription(message_class(msgtype), topic, callback,
                                 qos_profile_sensor_data)
    nodes[domain] = node
    executors[domain] = SingleThreadedExecutor(context=context)
    executors[domain].add_node(node)
topics = {domain: set() for domain in runs}  # every topic of the graph (ours included)
node_names = {domain: set() for domain in runs}
publishers = {domain: dict.fromkeys(runs[domain], 0) for domain in runs}  # most seen
def look():
    for domain, node in nodes.items():
        executors[domain].spin_once(timeout_sec=0.0)
        topics[domain] |= {name for name, _ in node.get_topic_names_and_types()}
        node_names[domain] |= set(node.get_node_names())
        for topic, most in publishers[domain].items():
            publishers[domain][topic] = max(most, node.count_publishers(topic))
    time.sleep(0.05)
def every_publisher_seen():
    return all(all(publishers[d].values()) for d in runs)
deadline = time.monotonic() + 90
while not all(clocks.values()) and time.monotonic() < deadline:
    look()
# Both sims are publishing now. Keep looking for at least 1 s, and until every publisher
# was discovered: under load one participant's discovery can lag another's by seconds.
until = time.monotonic() + 1.0
while time.monotonic() < until or (not every_publisher_seen() and time.monotonic() < deadline):
    look()
print(json.dumps({d: {"topics": sorted(topics[d]), "nodes": sorted(node_names[d]),
                      "publishers": publishers[d], "clock_messages": clocks[d]} for d in runs}))
for domain, node in nodes.items():
    executors[domain].shutdown()
    node.destroy_node()
    node.context.shutdown()
"""


def _message_counts(bag: Path) -> tuple[Counter[str], dict[str, object]]:
    """Messages per topic of the bag's MCAP file, and its decoded /vib_twin/config."""
    (file,) = sorted(bag.glob("*.mcap"))
    counts: Counter[str] = Counter()
    config: dict[str, object] = {}
    with file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == "/vib_twin/config":
                config = yaml.safe_load(msg.data)
    return counts, config


def _launch(repo_root: Path, script: str, scenario: str, out: Path, env: dict[str, str],
            duration: float) -> subprocess.Popen[str]:  # fmt: skip
    return subprocess.Popen(
        ["bash", str(repo_root / "launch" / script), scenario, str(out)],
        env={**env, "VIB_TWIN_SIM_ARGS": f"{SIM_ARGS} -p duration:={duration}"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=repo_root,
    )


def _domain(lines: StderrLines) -> int:
    lines.wait_for("launch: ROS domain", timeout=30)
    line = next(x for x in lines.lines if x.startswith("launch: ROS domain"))
    assert line.endswith("(private; set ROS_DOMAIN_ID to join another graph)\n"), line
    return int(line.split()[3])


def test_two_experiments_at_once_never_see_each_other(
    tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    env = {k: v for k, v in ros_env.items() if k != "ROS_DOMAIN_ID"}  # let them choose
    cab_bag, table_bag = tmp_path / "cab", tmp_path / "table"
    cab = _launch(repo_root, "cab_seat.sh", "bumps_one_side_4p4kmh", cab_bag, env, CAB_S)
    table = _launch(
        repo_root, "isolation_table.sh", "lcd_inspection_diagonal", table_bag, env, TABLE_S
    )
    probe = None
    logs = {cab: StderrLines(cab), table: StderrLines(table)}
    try:
        cab_domain, table_domain = _domain(logs[cab]), _domain(logs[table])
        # (a) different domains, neither the one this test session holds
        assert cab_domain != table_domain
        assert int(ros_env["ROS_DOMAIN_ID"]) not in (cab_domain, table_domain)
        runs = {str(cab_domain): CAB_TOPICS, str(table_domain): TABLE_TOPICS}
        probe = subprocess.Popen(
            [sys.executable, "-c", PROBE, json.dumps(runs)],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        probe_out, probe_err = probe.communicate(timeout=120)
        assert probe.returncode == 0, probe_err
        for proc in (cab, table):
            proc.wait(timeout=120)
    finally:
        stop(cab, table, *([probe] if probe else []))
    assert cab.returncode == 0, logs[cab].text()
    assert table.returncode == 0, logs[table].text()
    for proc, bag in ((cab, cab_bag), (table, table_bag)):
        assert proc.stdout is not None and proc.stdout.read() == f"{bag}\n"

    # (c) in each domain the probe, there while both sims published (they wait for it),
    # saw one publisher of each of its run's topics and nothing of the other run
    seen = json.loads(probe_out)
    cab_seen, table_seen = seen[str(cab_domain)], seen[str(table_domain)]
    assert cab_seen["clock_messages"] > 0 and table_seen["clock_messages"] > 0, seen
    assert cab_seen["publishers"] == dict.fromkeys(CAB_TOPICS, 1), seen
    assert table_seen["publishers"] == dict.fromkeys(TABLE_TOPICS, 1), seen
    cab_only, table_only = set(CAB_TOPICS) - set(TABLE_TOPICS), set(TABLE_TOPICS) - {"/clock"}
    assert not table_only & set(cab_seen["topics"]), seen
    assert not cab_only & set(table_seen["topics"]), seen
    assert {"cab_seat_sim", "bag_recorder"} <= set(cab_seen["nodes"])
    assert not {"isolation_table_sim", "stage_trajectory"} & set(cab_seen["nodes"]), seen
    assert {"isolation_table_sim", "stage_trajectory", "bag_recorder"} <= set(table_seen["nodes"])
    assert "cab_seat_sim" not in table_seen["nodes"], seen

    # (b) each bag holds exactly its own run: its topics, every sample once, one config
    cab_samples = round(CAB_S * RATE_HZ) + 1
    counts, config = _message_counts(cab_bag)
    assert counts == {**{t: cab_samples for t in CAB_TOPICS}, "/vib_twin/config": 1}
    assert (config["system"], config["scenario"]) == ("cab_seat", "bumps_one_side_4p4kmh")
    table_samples = round(TABLE_S * RATE_HZ) + 1
    counts, config = _message_counts(table_bag)
    assert counts == {
        "/table/imu": table_samples,
        "/table/joint_states": table_samples,
        "/clock": table_samples,
        "/xy_stage/joint_states": round(TABLE_S * STAGE_HZ) + 1,  # the stage follows /clock
        "/xy_stage/trajectory": 1,
        "/vib_twin/config": 1,
    }
    assert (config["system"], config["scenario"]) == ("isolation_table", "lcd_inspection_diagonal")
