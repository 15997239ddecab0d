"""Every executable answers ``--help`` and ``-h`` (also before ``--ros-args``) with its usage,
its parameters (name, default, unit, valid values) and its topics, with status 0 and without
starting ROS 2.

"Without starting ROS 2" is checked by running the executables with ``ROS_DOMAIN_ID`` set to
a value rcl refuses: ``rclpy.init`` fails on it (checked below for both kinds of node), so
a node that exits 0 under it never initialised rclpy, created no node and no DDS participant.
"""

from __future__ import annotations

import argparse
import ast
import os
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import ROOT, exe

from vib_twin.config import ParameterSpec, Schema, coerce, parse_overrides
from vib_twin.nodes.bag_player import build_parser as player_parser
from vib_twin.nodes.bag_recorder import build_parser as recorder_parser
from vib_twin.systems import SystemName, get_system
from vib_twin.systems.isolation_table import STAGE_SCHEMA
from vib_twin.systems.reflexion_joint import CONTROLLER_SCHEMA, RIG_SCHEMA

REFUSED_DOMAIN = "not_a_domain"  # rcl_init: "ROS_DOMAIN_ID is not an integral number"
IMU, JOINTS = "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState"
CLOCK, CONFIG = "rosgraph_msgs/msg/Clock", "std_msgs/msg/String"
TRAJECTORY, WRENCH = "trajectory_msgs/msg/JointTrajectory", "geometry_msgs/msg/WrenchStamped"


def _monitor_schema() -> Schema:
    from vib_twin.nodes.vibration_monitor import SCHEMA

    return SCHEMA


def _tracker_schema() -> Schema:
    from vib_twin.nodes.modal_tracker import SCHEMA

    return SCHEMA


# executable: (its schema, published topics, subscribed topics); a subscription that a
# parameter names is listed by that parameter
SCHEMA_NODES: dict[str, tuple[Callable[[], Schema], dict[str, str], dict[str, str]]] = {
    "cab_seat_sim": (
        lambda: get_system(SystemName.CAB_SEAT).schema,
        {
            "/clock": CLOCK,
            "/seat/imu": IMU,
            "/cab/imu": IMU,
            "/cab/joint_states": JOINTS,
            "/cab/mounts": JOINTS,
            "/vib_twin/config": CONFIG,
        },
        {"mount_imu_topics": IMU},
    ),
    "isolation_table_sim": (
        lambda: get_system(SystemName.ISOLATION_TABLE).schema,
        {
            "/clock": CLOCK,
            "/table/imu": IMU,
            "/table/joint_states": JOINTS,
            "/vib_twin/config": CONFIG,
        },
        {"/xy_stage/trajectory": TRAJECTORY},
    ),
    "stage_trajectory": (
        lambda: STAGE_SCHEMA,
        {"/xy_stage/trajectory": TRAJECTORY, "/xy_stage/joint_states": JOINTS},
        {"/clock": CLOCK},
    ),
    "joint_rig_sim": (
        lambda: RIG_SCHEMA,
        {
            "/clock": CLOCK,
            "/rig/actuator_state": JOINTS,
            "/rig/joint_states": JOINTS,
            "/rig/constraint_efforts": JOINTS,
            "/vib_twin/config": CONFIG,
        },
        {"/rig/actuator_wrench": WRENCH},
    ),
    "yaw_controller": (
        lambda: CONTROLLER_SCHEMA,
        {"/rig/actuator_wrench": WRENCH, "/yaw_test/reference": JOINTS},
        {"/rig/actuator_state": JOINTS},
    ),
    "vibration_monitor": (
        _monitor_schema,
        {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"},
        {"seat_topics": IMU, "table_topics": IMU},
    ),
    "modal_tracker": (
        _tracker_schema,
        {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"},
        {"each topic of topics": IMU, "input_topic": JOINTS},
    ),
}
# executable: (its own options' parser, the sections and what each must name)
OPTION_NODES = {
    "bag_player": (
        player_parser,
        {
            "publishes": ["each played bag topic", f"/clock [{CLOCK}]"],
            "services": ["/bag_player/pause", "[std_srvs/srv/SetBool]"],
        },
    ),
    "bag_recorder": (recorder_parser, {"subscribes to": ["each TOPIC given"]}),
}


def _console_scripts() -> set[str]:
    """The keys of setup.py's NODES, read without running setup()."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "NODES" for t in node.targets
        ):
            return set(ast.literal_eval(node.value))
    raise AssertionError("setup.py defines no NODES")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "ROS_DOMAIN_ID": REFUSED_DOMAIN}
    return subprocess.run(list(args), env=env, capture_output=True, text=True, timeout=120)


def _sections(text: str) -> dict[str, list[str]]:
    """The help's blocks, keyed by their first line (``publishes:``...), the lines below it."""
    out: dict[str, list[str]] = {}
    for block in text.split("\n\n"):
        head, *lines = block.splitlines()
        out[head.split(" (")[0].rstrip(":")] = lines
    return out


def test_every_node_of_setup_py_is_covered() -> None:
    assert _console_scripts() == set(SCHEMA_NODES) | set(OPTION_NODES)


def _assert_parameter_shown(spec: ParameterSpec, lines: list[str]) -> None:
    """``NAME = DEFAULT UNIT``, the default reading back as the schema's, then the range."""
    prefix = f"  {spec.name} = "
    found = [i for i, line in enumerate(lines) if line.startswith(prefix)]
    assert len(found) == 1, f"{spec.name}: {found}"
    shown = lines[found[0]].removeprefix(prefix)
    if spec.unit:
        assert shown.endswith(" " + spec.unit), f"{spec.name}: no unit {spec.unit!r}: {shown}"
        shown = shown.removesuffix(" " + spec.unit)
    value = parse_overrides([f"{spec.name}={shown}"])[spec.name]
    assert coerce(spec, value, "help") == coerce(spec, spec.default, "schema"), spec.name
    detail = lines[found[0] + 1]
    assert detail.strip().startswith(spec.valid_range()), f"{spec.name}: {detail}"
    assert spec.description in detail


@pytest.mark.parametrize("name", sorted(SCHEMA_NODES))
def test_schema_node_help_has_usage_parameters_and_topics(name: str) -> None:
    schema_of, published, subscribed = SCHEMA_NODES[name]
    # before --ros-args, with a parameter that would be refused if it were read
    result = _run(exe(name), "--help", "--ros-args", "-p", "no_such_parameter:=1")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    text = result.stdout
    assert text.startswith(f"usage: {name} [-h] [--ros-args")
    sections = _sections(text)
    schema = schema_of()
    for spec in schema.specs.values():
        _assert_parameter_shown(spec, sections["parameters"])
    assert len(sections["parameters"]) == 2 * len(schema.specs)  # nothing else listed
    for section, topics in (("publishes", published), ("subscribes to", subscribed)):
        lines = sections[section]
        assert len(lines) == len(topics), lines
        for topic, msgtype in topics.items():
            assert any(f"{topic} [{msgtype}]" in line for line in lines), (topic, lines)
    assert _run(exe(name), "-h").stdout == text


@pytest.mark.parametrize("name", sorted(OPTION_NODES))
def test_option_node_help_has_usage_options_with_defaults_and_topics(
    name: str, tmp_path: Path
) -> None:
    parser_of, wanted = OPTION_NODES[name]
    bag = tmp_path / "bag"
    own = ["-o", str(bag), "/seat/imu"] if name == "bag_recorder" else [str(bag)]
    result = _run(exe(name), *own, "--help", "--ros-args", "--log-level", "info")
    assert result.returncode == 0, result.stderr
    assert not bag.exists()  # no bag written, none read
    text = result.stdout
    assert text.startswith(f"usage: {name} [-h]")
    flat = " ".join(text.split())  # argparse wraps the help at the terminal's width
    parser = parser_of()
    for action in parser._actions:
        assert action.help, action.dest
        assert " ".join(action.help.split()) in flat, action.dest
        assert action.option_strings[-1] in flat if action.option_strings else action.dest in flat
        if action.default not in (None, False, [], argparse.SUPPRESS):
            assert f"(default {action.default}" in action.help, action.dest
    sections = _sections(text)
    for section, fragments in wanted.items():
        block = "\n".join(sections[section])
        for fragment in fragments:
            assert fragment in block, (section, fragment, block)
    assert _run(exe(name), "-h").stdout == text


@pytest.mark.parametrize(
    ("name", "args"),
    [("cab_seat_sim", ["--ros-args", "-p", "duration:=0.1"]), ("bag_recorder", ["-a"])],
)
def test_without_help_the_same_environment_stops_rclpy_init(name: str, args: list[str]) -> None:
    """The control: what ``--help`` exits 0 under, a node that goes on to start cannot (its
    check of ROS_DOMAIN_ID comes just before ``rclpy.init``, which refuses it too)."""
    result = _run(exe(name), *args)
    assert result.returncode == 2
    assert result.stderr == (
        f"error: ROS_DOMAIN_ID={REFUSED_DOMAIN!r} is not a ROS domain ID: valid are the "
        "integers 0-232 (0-101 are safe on Linux), or unset for domain 0\n"
    )


def test_an_argument_outside_ros_args_is_refused_in_one_line() -> None:
    result = _run(exe("cab_seat_sim"), "-p", "rate_hz:=500")  # --ros-args forgotten
    assert result.returncode == 2
    assert result.stderr == (
        "error: cab_seat_sim: unknown argument '-p'; parameters are given as --ros-args "
        "-p NAME:=VALUE (see --help)\n"
    )


def _params_file(path: Path, sections: dict[str, dict[str, object]]) -> str:
    path.write_text(
        "".join(f"{node}:\n  ros__parameters:\n" + "".join(f"    {k}: {v}\n" for k, v in
                params.items()) for node, params in sections.items())
    )  # fmt: skip
    return str(path)


def test_a_parameter_read_before_the_node_exists_is_what_rcl_gives_the_node(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    """cab_seat_sim chooses its class from ``ros_parameter`` (no probe node): for each
    command line it must be the value the node itself then declares from rcl."""
    import rclpy
    from rclpy.node import Node

    from vib_twin.nodes.ros_args import ros_parameter

    mount, scenario = {"base_excitation": "mount_imu"}, {"base_excitation": "scenario"}
    node_then_all = _params_file(tmp_path / "a.yaml", {"cab_seat_sim": scenario, "/**": mount})
    own = _params_file(tmp_path / "b.yaml", {"/cab_seat_sim": mount})
    renamed = _params_file(tmp_path / "c.yaml", {"seat2": mount, "/x/cab_seat_sim": mount})
    other_first = _params_file(tmp_path / "d.yaml", {"cab_seat_sim": {"rate_hz": 500.0}})
    # 'cab_seat_sim' and '/cab_seat_sim' are two names to rcl, each in its place
    both = _params_file(
        tmp_path / "e.yaml", {"cab_seat_sim": mount, "/**": mount, "/cab_seat_sim": scenario}
    )
    wild = _params_file(tmp_path / "f.yaml", {"/**/cab_seat_sim": mount, "/x/*": scenario})
    cases = [
        [],
        ["-p", "base_excitation:=mount_imu"],
        ["-p", "cab_seat_sim:base_excitation:=mount_imu"],
        ["-p", "other:base_excitation:=mount_imu"],
        ["--params-file", node_then_all],  # the /** section comes later: it wins
        ["-p", "base_excitation:=mount_imu", "--params-file", node_then_all],  # /** first
        ["--params-file", own, "-p", "base_excitation:=scenario"],
        ["-p", "base_excitation:=scenario", "--params-file", own],
        ["-p", "base_excitation:=mount_imu", "-p", "cab_seat_sim:base_excitation:=scenario"],
        [
            "--params-file",
            other_first,
            "-p",
            "base_excitation:=mount_imu",
            "-p",
            "cab_seat_sim:base_excitation:=scenario",
        ],  # fmt: skip
        ["-r", "__node:=seat2", "--params-file", renamed],
        ["-r", "__node:=seat2", "--params-file", own],
        ["-r", "__ns:=/x", "--params-file", renamed],
        ["-r", "__node:=seat2", "-r", "__node:=seat3", "--params-file", renamed],  # the first
        ["-r", "__node:=seat3", "-r", "cab_seat_sim:__node:=seat2", "--params-file", renamed],
        ["--params-file", both],
        ["--params-file", wild],
        ["-r", "__ns:=/x", "--params-file", wild],
        ["-r", "__ns:=/x/y", "--params-file", wild],
    ]
    seen = set()
    for case in cases:
        argv = ["cab_seat_sim", "--ros-args", *case]
        rclpy.init(args=argv, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
        try:
            node = Node("cab_seat_sim")
            declared = node.declare_parameter("base_excitation", "scenario").value
            node.destroy_node()
        finally:
            rclpy.shutdown()
        read = ros_parameter(argv[1:], "cab_seat_sim", "base_excitation") or "scenario"
        assert read == declared, case
        seen.add(declared)
    assert seen == {"mount_imu", "scenario"}


def test_vib_twin_help() -> None:
    result = _run(exe("vib-twin"), "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: vib-twin")
