"""The nodes' ``--ros-args`` are checked before rclpy starts, as ``vib-twin --config/--set``
checks its input (issue 15): an unknown or misspelt parameter, a params file with no section
for the node, a malformed file or ``-p`` rule, an invalid topic name, a key given twice are
refused in one line, exit 2; ROS's own parameters, wildcard sections, remapped node names
and files with several nodes' sections are taken as rclpy takes them.

"Before rclpy starts" is shown as in test_node_help.py: the executables run with a
``ROS_DOMAIN_ID`` that ``rclpy.init`` refuses, so a node that says what is wrong with its
arguments instead never initialised rclpy and made no DDS participant.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, exe, vib_twin

from vib_twin.config import node_values, parse_overrides
from vib_twin.errors import ConfigError
from vib_twin.nodes import (
    bag_player,
    bag_recorder,
    cab_seat_sim,
    isolation_table_sim,
    joint_rig_sim,
    stage_trajectory,
    vibration_monitor,
    yaw_controller,
)
from vib_twin.nodes.common import run_main
from vib_twin.nodes.node_help import NodeInterface
from vib_twin.nodes.ros_args import check_ros_args, read_ros_args
from vib_twin.systems import get_system, load_values

REFUSED_DOMAIN = "not_a_domain"  # rcl_init: "ROS_DOMAIN_ID is not an integral number"
INTERFACES: list[NodeInterface] = [
    m.INTERFACE
    for m in (
        cab_seat_sim,
        isolation_table_sim,
        stage_trajectory,
        joint_rig_sim,
        yaw_controller,
        vibration_monitor,
        bag_recorder,
        bag_player,
    )
]
WRONG_NODE = "wrong_node:\n  ros__parameters:\n    a: 1\n"
UNKNOWN_KEY = "cab_seat_sim:\n  ros__parameters:\n    mount_stifness: 1.0e6\n"
MALFORMED = "cab_seat_sim:\n  ros__parameters:\n    seat_mass: [1\n"  # the list never ends
DUPLICATE = (
    "cab_seat_sim:\n  ros__parameters:\n    seat_mass: 10.0\n    cab_mass: 300.0\n"
    "    seat_mass: 20.0\n"
)


def _file(tmp_path: Path, text: str, name: str = "params.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "ROS_DOMAIN_ID": REFUSED_DOMAIN}
    return subprocess.run(list(args), env=env, capture_output=True, text=True, timeout=120)


# (executable, its --ros-args given the tmp dir, the one line it must print)
REFUSED: dict[str, tuple[str, Callable[[Path], list[str]], Callable[[Path], str]]] = {
    "unknown -p key": (
        "cab_seat_sim",
        lambda d: ["-p", "mount_stifness:=1e6"],
        lambda d: "error: -p: unknown key 'mount_stifness'; did you mean 'mount_stiffness'?",
    ),
    "unknown key in a file": (
        "cab_seat_sim",
        lambda d: ["--params-file", _file(d, UNKNOWN_KEY)],
        lambda d: (
            f"error: {d / 'params.yaml'}: unknown key 'mount_stifness'; did you mean "
            "'mount_stiffness'?"
        ),
    ),
    "only another node's section": (
        "cab_seat_sim",
        lambda d: ["--params-file", _file(d, WRONG_NODE)],
        lambda d: (
            f"error: {d / 'params.yaml'}: no parameters for node 'cab_seat_sim' (expected "
            "a section 'cab_seat_sim' or '/cab_seat_sim', '/**' or a wildcard name matching it, "
            "with 'ros__parameters'); found: ['wrong_node']"
        ),
    ),
    "malformed file": (
        "cab_seat_sim",
        lambda d: ["--params-file", _file(d, MALFORMED)],
        lambda d: (
            f"error: {d / 'params.yaml'}: line 4 is not valid YAML (did not find expected "
            "',' or ']'; while parsing a flow sequence from line 3)"
        ),
    ),
    "malformed -p": (
        "cab_seat_sim",
        lambda d: ["-p", "seat_topics:=[/seat/imu"],
        lambda d: (
            "error: -p 'seat_topics:=[/seat/imu': '[/seat/imu' is not a YAML value (did "
            "not find expected ',' or ']'; while parsing a flow sequence from line 1)"
        ),
    ),
    "invalid topic name": (
        "vibration_monitor",
        lambda d: ["-p", "seat_topics:=[bad topic]"],
        lambda d: (
            "error: -p: seat_topics: topic 'bad topic' is not a valid ROS topic name (topic "
            "name must not contain characters other than alphanumerics, '_', '~', '{', or '}')"
        ),
    ),
    "duplicate key": (
        "cab_seat_sim",
        lambda d: ["--params-file", _file(d, DUPLICATE)],
        lambda d: f"error: {d / 'params.yaml'}: key 'seat_mass' is given twice (lines 3 and 5)",
    ),
    "a list of two types": (
        "cab_seat_sim",
        lambda d: ["-p", "mount_stiffness:=[1, 2.0, 3.0, 4.0]"],
        lambda d: (
            "error: -p 'mount_stiffness:=[1, 2.0, 3.0, 4.0]': mount_stiffness = [1, 2.0, "
            "3.0, 4.0] mixes double and integer values; a ROS 2 list holds values of one type; "
            "write 2.0, not 2, in a list of numbers"
        ),
    ),
    "ROS's own parameter of a wrong type": (
        "yaw_controller",
        lambda d: ["-p", "use_sim_time:=5"],
        lambda d: "error: -p: use_sim_time = 5 is invalid; valid: true or false",
    ),
    "a namespace rcl refuses": (
        "joint_rig_sim",
        lambda d: ["-r", "__ns:=/x/"],
        lambda d: (
            "error: -r __ns:=/x/: '/x/' is not a valid ROS namespace (namespace must not "
            "end with a '/', unless only a '/')"
        ),
    ),
    "a parameter to a node of options": (
        "bag_recorder",
        lambda d: ["-p", "topics:=[/seat/imu]"],
        lambda d: (
            "error: -p: bag_recorder takes no ROS parameters (topics); its options are "
            "command-line arguments (see bag_recorder --help)"
        ),
    ),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_node_refuses_bad_ros_args_in_one_line_before_rclpy_starts(
    case: str, tmp_path: Path
) -> None:
    executable, args, line = REFUSED[case]
    own = ["-o", str(tmp_path / "bag"), "/seat/imu"] if executable == "bag_recorder" else []
    result = _run(exe(executable), *own, "--ros-args", *args(tmp_path))
    assert result.returncode == 2, result.stderr
    assert result.stderr == line(tmp_path) + "\n"  # not rcl's ROS_DOMAIN_ID error: no rclpy
    assert not (tmp_path / "bag").exists()  # nothing written


@pytest.mark.parametrize(
    ("args", "start"),
    [
        (["--bogus"], "error: --ros-args: unknown ROS arguments ['--bogus'] (see --help)"),
        (
            ["--log-level", "bogus"],
            "error: ROS 2 refused to start: failed to initialize rcl: Couldn't parse log "
            "level: '--log-level bogus'. Error: Argument does not use a valid severity level",
        ),
        (["-r", "foo"], "error: ROS 2 refused to start: failed to initialize rcl: Couldn't "),
    ],
)
def test_what_rcl_alone_refuses_is_one_line_too(
    args: list[str], start: str, refusing_node_env: dict[str, str]
) -> None:
    """rcl's own log line ("Failed to parse global arguments") is held back: one line."""
    result = subprocess.run(
        [exe("stage_trajectory"), "--ros-args", *args],
        env=refusing_node_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.startswith(start) and result.stderr.count("\n") == 1, result.stderr
    assert ", at /" not in result.stderr  # rcl's source locations are left out


def _refused_in_process(
    interface: NodeInterface, *ros_args: str, own: tuple[str, ...] = ()
) -> tuple[int, str]:
    """run_main's status and stderr for the arguments; the body must never run."""

    def body(stop: Any) -> int:
        raise AssertionError("the node body ran: the arguments were not refused")

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        status = run_main(body, [interface.executable, *own, "--ros-args", *ros_args], interface)
    return status, err.getvalue()


@pytest.mark.parametrize("interface", INTERFACES, ids=lambda i: i.executable)
def test_every_node_refuses_a_misspelt_parameter_and_one_for_another_node(
    interface: NodeInterface, tmp_path: Path
) -> None:
    own = ("-o", str(tmp_path / "b"), "/x") if interface.executable == "bag_recorder" else ()
    own = (str(tmp_path),) if interface.executable == "bag_player" else own
    if interface.schema is None:
        status, err = _refused_in_process(interface, "-p", "rate:=2.0", own=own)
        assert status == 2 and err.startswith(
            f"error: -p: {interface.executable} takes no ROS parameters (rate)"
        ), err
        return
    name = next(iter(interface.schema.specs))
    typo = name[:-1] + name[-1] * 2  # one letter doubled
    status, err = _refused_in_process(interface, "-p", f"{typo}:=1")
    assert (status, err) == (2, f"error: -p: unknown key '{typo}'; did you mean '{name}'?\n")
    wrong = _file(tmp_path, WRONG_NODE)
    status, err = _refused_in_process(interface, "--params-file", wrong)
    assert status == 2 and err.startswith(
        f"error: {wrong}: no parameters for node '{interface.executable}' "
    )
    assert err.endswith("found: ['wrong_node']\n") and err.count("\n") == 1


@pytest.mark.parametrize(
    "text",
    [
        UNKNOWN_KEY,
        DUPLICATE,
        WRONG_NODE,
        MALFORMED,
        "cab_seat_sim:\n  ros__parameters:\n    seat_mass: -1.0\n",
        "cab_seat_sim:\n  ros__parameters:\n    mount_x: [1, 2.0, 3.0, 4.0]\n",
        "cab_seat_sim:\n  ros__parameters:\n    imu:\n      x: 1\n      x: 2\n",  # nested
        "cab_seat_sim:\n  ros__parameters:\n",  # rcl refuses it
        "cab_seat_sim:\n  ros__parameters: {}\n  seat_mass: 1.0\n",  # beside ros__parameters
        "/**:\n  ros__parameters:\n    use_sim_time: 1\n",
    ],
)
def test_the_node_and_vib_twin_refuse_a_params_file_in_the_same_words(
    text: str, tmp_path: Path
) -> None:
    path = Path(_file(tmp_path, text))
    with pytest.raises(ConfigError) as command:
        load_values(get_system("cab_seat"), path, {})
    with pytest.raises(ConfigError) as node:
        check_ros_args(
            ["--ros-args", "--params-file", str(path)],
            "cab_seat_sim",
            cab_seat_sim.INTERFACE.schema,
        )
    assert str(node.value) == str(command.value)
    assert str(command.value).startswith(f"{path}: ") and "\n" not in str(command.value)


@pytest.mark.parametrize(
    ("item", "problem"),
    [
        ("mount_stifness=1e6", "unknown key 'mount_stifness'; did you mean 'mount_stiffness'?"),
        ("seat_mass=-1.0", "seat_mass = -1.0 is invalid; valid: "),
        ("rate_hz=fast", "rate_hz = 'fast' is invalid; valid: a number"),
    ],
)
def test_p_is_refused_as_set_is(item: str, problem: str) -> None:
    key, _, value = item.partition("=")
    with pytest.raises(ConfigError) as command:
        load_values(get_system("cab_seat"), None, parse_overrides([item]))
    with pytest.raises(ConfigError) as node:
        check_ros_args(
            ["--ros-args", "-p", f"{key}:={value}"], "cab_seat_sim", cab_seat_sim.INTERFACE.schema
        )
    assert str(command.value).startswith("--set: " + problem), command.value
    assert str(node.value) == "-p: " + str(command.value).removeprefix("--set: ")


def test_topic_parameters_are_checked_by_ros_rules_in_every_node(tmp_path: Path) -> None:
    mounts = "cab_seat_sim:\n  ros__parameters:\n    mount_imu_topics: [/m1, /m2, 'm 3', /m4]\n"
    with pytest.raises(ConfigError, match=r": mount_imu_topics: topic 'm 3' is not a valid ROS"):
        check_ros_args(
            ["--params-file", _file(tmp_path, mounts)],
            "cab_seat_sim",
            cab_seat_sim.INTERFACE.schema,
        )
    monitor = vibration_monitor.INTERFACE.schema
    with pytest.raises(ConfigError, match=r"^-p: table_topics: topic '/table/' is not a valid"):
        check_ros_args(["-p", "table_topics:=[/table/]"], "vibration_monitor", monitor)
    # relative names, substitutions and the monitor's 'none' are valid ROS names
    check_ros_args(
        ["-p", "seat_topics:=[seat/imu, ~/imu]", "-p", "table_topics:=[none]"],
        "vibration_monitor",
        monitor,
    )


def test_bag_player_checks_its_topic_names_by_ros_rules() -> None:
    with pytest.raises(
        ConfigError,
        match=r"^--remap '/seat/imu:=bad topic': topic 'bad topic' is not a valid ROS topic "
        r"name \(topic name must not contain",
    ):
        bag_player._remaps(["/seat/imu:=bad topic"], ["/seat/imu"])
    assert bag_player._remaps(["/seat/imu:=replay/imu"], ["/seat/imu"]) == {
        "/seat/imu": "/replay/imu"
    }


def _declared(argv: list[str], node_name: str, domain: int) -> dict[str, Any]:
    """Every parameter rclpy gives the node (created as ``node_name``) from ``argv``."""
    import rclpy
    from rclpy.node import Node

    rclpy.init(args=argv, domain_id=domain)
    try:
        node = Node(node_name, automatically_declare_parameters_from_overrides=True)
        names = node.list_parameters([], 0).names
        values = {n: node.get_parameter(n).value for n in names}
        node.destroy_node()
    finally:
        rclpy.shutdown()
    return values


ACCEPTED = {
    "ROS's own parameters": [
        "-p",
        "use_sim_time:=true",
        "-p",
        "qos_overrides./seat/imu.publisher.depth:=5",
    ],
    "a /** section": ["--params-file", "{all}"],
    "-r __node:=other with an other: section": ["-r", "__node:=other", "--params-file", "{other}"],
    "-r __ns:=/x with a /x/cab_seat_sim: section": ["-r", "__ns:=/x", "--params-file", "{ns}"],
    "a namespace nested in the file": ["-r", "__ns:=/x", "--params-file", "{nested}"],
    "wildcards": ["-r", "__ns:=/x/y", "--params-file", "{wild}"],
    "several nodes' sections": ["--params-file", "{several}", "-p", "cab_seat_sim:duration:=1.0"],
}
FILES = {
    "all": {"/**": {"duration": 0.5, "use_sim_time": "false"}},
    "other": {"other": {"duration": 0.5}},
    "ns": {"/x/cab_seat_sim": {"duration": 0.5}, "/**": {"rate_hz": 500.0}},
    "wild": {
        "/**/cab_seat_sim": {"duration": 0.5},
        "/x/*/cab_seat_sim": {"rate_hz": 500.0},
        "/*": {"real_time_factor": 0.0},
    },
    "several": {
        "cab_seat_sim": {"duration": 0.5},
        "stage_trajectory": {"no_such_key": 1},
        "/other/cab_seat_sim": {"no_such_key": 1},
    },
}
NESTED = "x:\n  cab_seat_sim:\n    ros__parameters:\n      duration: 0.5\n"


def _sections(sections: dict[str, dict[str, object]]) -> str:
    """A params file of these node sections."""
    return "".join(
        f"{node}:\n  ros__parameters:\n" + "".join(f"    {k}: {v}\n" for k, v in params.items())
        for node, params in sections.items()
    )


@pytest.mark.parametrize("case", list(ACCEPTED))
def test_accepted_arguments_give_the_node_what_rclpy_gives_it(
    case: str, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    files = {k: _file(tmp_path, _sections(v), f"{k}.yaml") for k, v in FILES.items()}
    files["nested"] = _file(tmp_path, NESTED, "nested.yaml")
    ros = ["--ros-args", *(a.format(**files) for a in ACCEPTED[case])]
    check_ros_args(ros, "cab_seat_sim", cab_seat_sim.INTERFACE.schema)  # accepted
    args = read_ros_args(ros, "cab_seat_sim")
    ours, _ = node_values([s for setting in args.settings for s in setting.sections], args.node)
    assert ours  # each case sets something
    rclpy_values = _declared(["cab_seat_sim", *ros], "cab_seat_sim", int(ros_env["ROS_DOMAIN_ID"]))
    assert {k: rclpy_values.get(k) for k in ours} == ours
    assert set(rclpy_values) - set(ours) <= {"use_sim_time", "start_type_description_service"}


def test_a_remapped_node_runs_on_the_sections_for_its_name(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    params = _file(
        tmp_path,
        "/**:\n  ros__parameters:\n    use_sim_time: false\n"
        "    qos_overrides./seat/imu.publisher.depth: 10\n"
        "/x/seat2:\n  ros__parameters:\n    duration: 0.2\n    real_time_factor: 0.0\n"
        "stage_trajectory:\n  ros__parameters:\n    scenario: raster_scan\n",
    )
    result = subprocess.run(
        [exe("cab_seat_sim"), "--ros-args", "-r", "__node:=seat2", "-r", "__ns:=/x",
         "--params-file", params, "-p", "use_sim_time:=false"],
        env=ros_env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "201 samples at 1000 Hz, real-time factor 0" in result.stderr  # /x/seat2's values
    assert "scenario done: 201 samples" in result.stderr


def test_a_launch_script_gives_one_file_of_several_sections_to_two_nodes(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    """isolation_table.sh passes its params file to stage_trajectory and isolation_table_sim;
    with ROS's own parameters in a /** section added, both run and the bag is whole."""
    params = tmp_path / "table.yaml"
    params.write_text(
        (ROOT / "config" / "isolation_table.yaml").read_text()
        + "/**:\n  ros__parameters:\n    use_sim_time: false\n"
        "    qos_overrides./table/imu.publisher.depth: 100\n"
    )
    out = tmp_path / "bag"
    env = {**ros_env, "VIB_TWIN_PARAMS": str(params),
           "VIB_TWIN_SIM_ARGS": "-p duration:=0.5 -p real_time_factor:=0.0"}  # fmt: skip
    result = subprocess.run(
        ["bash", str(ROOT / "launch" / "isolation_table.sh"), "lcd_inspection_diagonal", str(out)],
        env=env, capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout == f"{out}\n"
    assert "/table/imu: 501" in result.stderr and "/xy_stage/trajectory: 1" in result.stderr


def test_bag_recorder_refuses_an_invalid_topic_at_once(
    tmp_path: Path, refusing_node_env: dict[str, str]
) -> None:
    out = tmp_path / "B"
    result = subprocess.run(
        [exe("bag_recorder"), "-o", str(out), "/seat/imu", "bad topic"],
        env=refusing_node_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr == (
        "error: bag_recorder: topic 'bad topic' is not a valid ROS topic name (topic name must "
        "not contain characters other than alphanumerics, '_', '~', '{', or '}')\n"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (
            ["--remap", "/seat/imu:=bad topic"],
            "error: --remap '/seat/imu:=bad topic': topic 'bad topic' is not a valid ROS topic "
            "name (topic name must not contain characters other than alphanumerics, '_', '~', "
            "'{', or '}')",
        ),
        (
            ["--topics", "/seat/imu/"],
            "error: --topics: topic '/seat/imu/' is not a valid ROS topic name (topic name must "
            "not end with a forward slash)",
        ),
    ],
)
def test_bag_player_refuses_an_invalid_topic_name_in_one_line(
    args: list[str], line: str, tmp_path: Path, refusing_node_env: dict[str, str]
) -> None:
    bag = tmp_path / "bag"
    vib_twin("simulate", "cab_seat", "--scenario", "flat_6kmh", "--duration", "0.1",
             "--out", str(bag))  # fmt: skip
    result = subprocess.run(
        [exe("bag_player"), str(bag), *args, "--discovery-settle", "0"],
        env=refusing_node_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert (result.returncode, result.stderr) == (2, line + "\n")


def test_a_key_given_twice_in_a_config_file_is_refused_and_layers_stay_normal(
    tmp_path: Path,
) -> None:
    dup = _file(tmp_path, DUPLICATE, "dup.yaml")
    out = tmp_path / "bag"
    result = vib_twin("simulate", "cab_seat", "--config", dup, "--scenario", "flat_6kmh",
                      "--duration", "0.1", "--out", str(out), check=False)  # fmt: skip
    assert result.returncode == 2
    assert (
        result.stderr == f"vib-twin: error: {dup}: key 'seat_mass' is given twice (lines 3 and 5)\n"
    )
    assert not out.exists()
    # one file over another (the packaged one, then --config, then --set): the last wins
    one = _file(tmp_path, "cab_seat_sim:\n  ros__parameters:\n    seat_mass: 20.0\n", "one.yaml")
    system = get_system("cab_seat")
    assert load_values(system, Path(one), {})["seat_mass"] == 20.0
    assert load_values(system, Path(one), {"seat_mass": 30.0})["seat_mass"] == 30.0
    # and every reader of YAML refuses it: a scenarios file too
    scenarios = _file(tmp_path, "a:\n  road: bumps\n  road: iso8608\n", "scenarios.yaml")
    result = vib_twin("simulate", "cab_seat", "--set", f"scenarios_file={scenarios}",
                      "--scenario", "a", "--out", str(out), check=False)  # fmt: skip
    assert result.returncode == 2
    assert (
        result.stderr
        == f"vib-twin: error: {scenarios}: key 'road' is given twice (lines 2 and 3)\n"
    )


@pytest.mark.parametrize(
    ("interface", "domain"),
    [(i, "robot") for i in INTERFACES] + [(INTERFACES[0], "233"), (INTERFACES[0], "-1")],
    ids=lambda x: x if isinstance(x, str) else x.executable,
)
def test_every_node_refuses_a_bad_ros_domain_id_as_the_launch_scripts_do(
    interface: NodeInterface, domain: str, tmp_path: Path
) -> None:
    """The launch scripts' words (valid 0-232), not rcl's "not an integral number" (which
    also let 233 through to fail later in the middleware); nothing written."""
    own = (
        ["-o", str(tmp_path / "bag"), "/seat/imu"] if interface.executable == "bag_recorder" else []
    )
    if interface.executable == "bag_player":
        own = [str(ROOT / "bags" / "reference" / "cab_seat_bumps_both_sides_400hz")]
    env = {**os.environ, "ROS_DOMAIN_ID": domain}
    result = subprocess.run(
        [exe(interface.executable), *own], env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr == (
        f"error: ROS_DOMAIN_ID={domain!r} is not a ROS domain ID: valid are the integers "
        "0-232 (0-101 are safe on Linux), or unset for domain 0\n"
    )
    assert not (tmp_path / "bag").exists()
