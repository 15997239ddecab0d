"""The yaw test live over DDS: rig + controller + recorder in lockstep, and its faults."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import StderrLines, child_pid, exe, stop, vib_twin
from test_live_cab_seat import _bag_is_complete, ns, read_bag

DURATION = 2.5  # s: the first period (2 s) and a quarter period of test after it
TOPICS = ["/rig/actuator_state", "/rig/actuator_wrench", "/rig/joint_states",
          "/rig/constraint_efforts", "/yaw_test/reference", "/vib_twin/config"]  # fmt: skip


def _rows(msgs: list, fields: tuple[str, ...]) -> np.ndarray:  # type: ignore[type-arg]
    out = []
    for m in msgs:
        if hasattr(m, "wrench"):
            f, t = m.wrench.force, m.wrench.torque
            out.append([ns(m.header.stamp), f.x, f.y, f.z, t.x, t.y, t.z])
        else:
            out.append([ns(m.header.stamp), *(v for name in fields for v in getattr(m, name))])
    return np.array(out)


@pytest.fixture(scope="module")
def live_bag(
    tmp_path_factory: pytest.TempPathFactory, ros_env: dict[str, str], repo_root: Path
) -> Path:
    out = tmp_path_factory.mktemp("live_yaw") / "yaw_live"
    result = subprocess.run(
        ["bash", str(repo_root / "launch" / "yaw_test.sh"), str(out)],
        env={**ros_env, "VIB_TWIN_RIG_ARGS": f"-p duration:={DURATION}"},
        capture_output=True,
        text=True,
        timeout=240,
        cwd=repo_root,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == str(out)
    return out


@pytest.fixture(scope="module")
def offline_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("offline_yaw") / "yaw_offline"
    vib_twin(
        "simulate", "reflexion_joint", "--scenario", "yaw_test", "--duration", str(DURATION),
        "--out", str(out),
    )  # fmt: skip
    return out


def test_live_lockstep_bag_equals_the_offline_run(live_bag: Path, offline_bag: Path) -> None:
    live, offline = read_bag(live_bag), read_bag(offline_bag)
    fast, slow = round(DURATION * 1e4) + 1, round(DURATION * 1e3) + 1
    expected = {
        "/rig/actuator_state": fast,  # every 0.1 ms control period
        "/rig/actuator_wrench": fast,
        "/rig/joint_states": slow,  # 1 kHz
        "/rig/constraint_efforts": slow,
        "/yaw_test/reference": slow,
    }
    for topic, count in expected.items():
        fields = ("effort",) if topic == "/rig/constraint_efforts" else ("position", "velocity")
        a, b = _rows(live[topic], fields), _rows(offline[topic], fields)
        assert a.shape[0] == count, topic
        np.testing.assert_array_equal(np.diff(a[:, 0]), 1e9 * DURATION / (count - 1))
        # acceptance: 1e-9 relative; the same model object and controller: bit for bit
        np.testing.assert_array_equal(a, b, err_msg=topic)
    assert _bag_is_complete(live_bag)["/rig/actuator_state"] == fast


def test_live_yaw_test_tracks_within_one_percent_and_holds_exactly(live_bag: Path) -> None:
    result = vib_twin("analyze", str(live_bag), "--json")
    y = json.loads(result.stdout)["yaw_test"]
    assert y["yaw_amplitude_rad"] == pytest.approx(math.pi / 18, rel=1e-6)
    assert y["tracking"]["rms_percent_of_amplitude"] < 1.0
    assert y["held_dof_max_abs"] == {"ball_y": 0.0, "ball_z": 0.0, "pitch": 0.0, "roll": 0.0}
    joints = read_bag(live_bag)["/rig/joint_states"]
    yaw = np.array([m.position[4] for m in joints])
    assert np.max(np.abs(yaw)) == pytest.approx(math.pi / 18, rel=0.01)  # it really yaws


def _start(ros_env: dict[str, str], *cmd: str) -> subprocess.Popen[str]:
    return subprocess.Popen(list(cmd), env=ros_env, stderr=subprocess.PIPE, text=True)


def test_controller_loss_stops_the_rig_with_an_error_and_a_complete_bag(
    tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    out = tmp_path / "lost"
    launcher = subprocess.Popen(
        ["bash", str(repo_root / "launch" / "yaw_test.sh"), str(out)],
        env={**ros_env, "VIB_TWIN_RIG_ARGS": "-p command_timeout:=1.0"},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=repo_root,
    )  # fmt: skip
    lines = StderrLines(launcher)
    try:
        lines.wait_for("steps of 100000 ns, lockstep", timeout=60)  # the test has started
        time.sleep(1.0)
        assert launcher.poll() is None, lines.text()
        os.kill(child_pid(launcher.pid, "yaw_controller"), signal.SIGKILL)  # dies without a word
        t0 = time.monotonic()
        launcher.wait(timeout=20)
        stopped_after = time.monotonic() - t0
        stderr = lines.text()
    finally:
        stop(launcher)
    assert launcher.returncode == 2, stderr  # the rig's status
    assert stopped_after < 10.0  # the 1 s timeout, the acknowledgement wait, the shutdown
    assert "error: no command on /rig/actuator_wrench for step" in stderr
    assert "command_timeout = 1 s" in stderr
    # the launcher names the process that failed, and how
    assert "launch: yaw_controller failed (killed by signal 9 (KILL)) during the test" in stderr
    assert "joint_rig_sim stopped with status 2" in stderr
    assert launcher.stdout is not None and launcher.stdout.read().strip() == str(out)
    counts = _bag_is_complete(out)
    # the rig waited for the command of step k: states t_0..t_k are in the bag, and every
    # command the controller sent, t_0..t_k-1, or t_k too when the kill fell between its
    # delivery to the recorder and to the rig
    waited = re.search(r"no command on /rig/actuator_wrench for step (\d+) ", stderr)
    assert waited is not None, stderr
    k = int(waited.group(1))
    assert 500 < k < 40000
    assert counts["/rig/actuator_state"] == k + 1
    assert counts["/rig/actuator_wrench"] in (k, k + 1)


def test_rig_without_its_controller_says_once_what_it_waits_for_and_how_long(
    ros_env: dict[str, str],
) -> None:
    rig = subprocess.run(
        [exe("joint_rig_sim"), "--ros-args", "-p", "wait_timeout:=2.0",
         "-p", "wait_for_subscribers:=1"],
        env=ros_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert rig.returncode == 2, rig.stderr
    lines = [line for line in rig.stderr.splitlines() if line.strip()]
    waiting = [i for i, line in enumerate(lines) if "waiting up to" in line]
    assert len(waiting) == 1, rig.stderr  # once, though it polls the graph for 2 s
    said = lines[waiting[0]]
    assert (
        "waiting up to wait_timeout = 2 s for yaw_controller (a publisher of "
        "/rig/actuator_wrench that subscribes to /rig/actuator_state) and for 1 recorder(s) "
        "(wait_for_subscribers = 1) subscribed to /rig/actuator_state, /rig/joint_states, "
        "/rig/constraint_efforts, /rig/actuator_wrench, /yaw_test/reference"
    ) in said
    # then, when the wait is over, the error says what was missing
    assert lines[-1].startswith("error: after wait_timeout = 2 s: 0 publisher(s) of ")
    assert "(is yaw_controller running?)" in lines[-1]
    assert waiting[0] < len(lines) - 1


def test_rig_loss_lets_the_controller_exit_cleanly(ros_env: dict[str, str]) -> None:
    ctrl = _start(ros_env, exe("yaw_controller"), "--ros-args", "-p", "idle_timeout:=1.0")
    rig = _start(ros_env, exe("joint_rig_sim"), "--ros-args", "-p", "duration:=60.0")
    lines = StderrLines(ctrl)
    rig_lines = StderrLines(rig)
    try:
        rig_lines.wait_for("steps of 100000 ns, lockstep", timeout=60)
        time.sleep(0.5)
        rig.kill()  # the rig dies mid-test
        rig.wait()
        ctrl.wait(timeout=20)
    finally:
        stop(ctrl, rig)
    assert ctrl.returncode == 0, lines.text()
    assert "the rig has stopped; exiting" in lines.text()


PARAMETER_CHANGE = """
import sys, rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
rclpy.init()
node = Node("parameter_probe")
client = AsyncParameterClient(node, "yaw_controller")
assert client.wait_for_services(timeout_sec=20.0), "no parameter services"
future = client.set_parameters([Parameter("proportional_gain", value=-5.0)])
rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
for result in future.result().results:
    print(result.successful, result.reason)
"""


def test_parameter_changes_at_run_time_are_refused(ros_env: dict[str, str]) -> None:
    ctrl = _start(ros_env, exe("yaw_controller"))
    try:
        probe = subprocess.run([sys.executable, "-c", PARAMETER_CHANGE], env=ros_env,
                               capture_output=True, text=True, timeout=60)  # fmt: skip
        assert ctrl.poll() is None  # still running, with its parameters unchanged
    finally:
        stop(ctrl)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.split(None, 1) == [
        "False",
        "proportional_gain: parameters are fixed for a run; restart the node to change them\n",
    ]
    assert ctrl.returncode == 0


ROGUE = """
import math, sys, rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from geometry_msgs.msg import WrenchStamped
from vib_twin.ros_interface import SENSOR_QOS
rclpy.init()
node = Node("rogue_controller")
pub = node.create_publisher(WrenchStamped, "/rig/actuator_wrench", SENSOR_QOS)
reference = node.create_publisher(JointState, "/yaw_test/reference", SENSOR_QOS)  # silent
def answer(msg):
    w = WrenchStamped()
    w.header.stamp = msg.header.stamp
    w.wrench.force.x = float(sys.argv[1])  # a broken controller, with the right stamp
    pub.publish(w)
node.create_subscription(JointState, "/rig/actuator_state", answer, SENSOR_QOS)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


@pytest.mark.parametrize("force", ["nan", "1e300"])
def test_non_finite_commands_are_never_integrated(
    tmp_path: Path, ros_env: dict[str, str], force: str
) -> None:
    out = tmp_path / "rogue"
    rec = _start(ros_env, exe("bag_recorder"), "-o", str(out), *TOPICS)
    rogue = _start(ros_env, sys.executable, "-c", ROGUE, force)
    try:
        rig = subprocess.run(
            [exe("joint_rig_sim"), "--ros-args", "-p", "wait_for_subscribers:=1",
             "-p", "command_timeout:=1.0"],
            env=ros_env, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    finally:
        stop(rogue)
        stop(rec)
    assert rig.returncode == 2, rig.stderr
    if force == "nan":
        assert "command ignored: non-finite command F_X = nan" in rig.stderr  # throttled
        assert "for step 0 " in rig.stderr and "bad commands ignored" in rig.stderr
    else:  # finite, so integrated once: the rig stops before it publishes what came of it
        assert "rig diverged at step 1 (t = 0.0001 s) under the command F_X = 1e+300 N" in (
            rig.stderr
        )
    bag = read_bag(out)
    assert len(bag["/rig/actuator_state"]) == 1  # the rig stayed at step 0
    for m in bag["/rig/joint_states"]:
        assert all(math.isfinite(v) for v in [*m.position, *m.velocity])


def test_free_running_mode_stops_cleanly_instead_of_publishing_nan(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "free_running"
    rec = _start(ros_env, exe("bag_recorder"), "-o", str(out), *TOPICS)
    ctrl = _start(ros_env, exe("yaw_controller"))
    try:
        rig = subprocess.run(
            [exe("joint_rig_sim"), "--ros-args", "-p", "wait_for_subscribers:=1",
             "-p", "lockstep:=false", "-p", "duration:=1.0"],
            env=ros_env, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    finally:
        stop(ctrl)
        stop(rec)
    # the latest command over DDS is a step or more late: at these gains that diverges
    # (yaw_test.py) unless the scheduling happens to keep up; either way nothing non-finite
    assert rig.returncode in (0, 2), rig.stderr
    if rig.returncode == 2:
        assert "free-running rig diverged at step" in rig.stderr
    bag = read_bag(out)
    assert bag["/rig/actuator_state"]
    for topic in ("/rig/actuator_state", "/rig/joint_states"):
        for m in bag[topic]:
            assert all(math.isfinite(v) for v in [*m.position, *m.velocity]), topic


def test_rig_refuses_a_scenario_it_cannot_run(refusing_node_env: dict[str, str]) -> None:
    result = subprocess.run(
        [exe("joint_rig_sim"), "--ros-args", "-p", "scenario:=free_response"],
        env=refusing_node_env, capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert result.returncode == 2
    assert "scenario = 'free_response' is a free run" in result.stderr
    assert "vib-twin simulate reflexion_joint" in result.stderr


def test_msg_examples_have_the_live_structure(live_bag: Path, repo_root: Path) -> None:
    import yaml
    from test_live_cab_seat import _same_structure, _stamp_of, message_to_dict

    msgs = read_bag(live_bag)
    folder = repo_root / "msg_examples" / "reflexion_joint"
    files = sorted(folder.glob("*.yaml"))
    assert len(files) == 7
    for path in files:
        topic = "/" + path.stem.replace("__", "/")
        if topic in ("/vib_twin/config", "/clock"):
            continue  # not recorded by the launcher / free text
        example = yaml.safe_load(path.read_text())
        live = next(message_to_dict(m) for m in msgs[topic] if ns(_stamp_of(m)) == 2_000_000_000)
        assert _same_structure(example, live), topic
