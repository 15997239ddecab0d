"""A node's ``--ros-args``, read before rclpy starts the way rcl and rclpy will read them.

rcl parses them in ``rclpy.init`` and raises on a malformed params file or ``-p`` rule (a
traceback), and a node takes from them only the parameters it declares: a misspelt one, or
a file with only another node's section, is silently dropped and the node runs on its
defaults. So :func:`check_ros_args` reads them first, with the readers and the schema
check of ``vib-twin --config/--set`` (:mod:`vib_twin.config`), and refuses in one line
what the command would refuse (and ROS would ignore), besides ROS's own parameters
(``use_sim_time``, ``qos_overrides.*``); topic names are checked by ROS's rules
(:func:`topic_name`). What rcl still refuses after that (an unknown ``--ros-args`` flag, a
bad ROS_DOMAIN_ID) comes out as one line too (:func:`one_ros_error_line`).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.exceptions import InvalidTopicNameException, NameValidationException
from rclpy.expand_topic_name import expand_topic_name
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name
from rclpy.validate_topic_name import validate_topic_name

from vib_twin.config import (
    ParameterValue,
    Schema,
    check_ros_value,
    node_parameters,
    node_values,
    params_sections,
    read_value,
    shown,
    without_ros_parameters,
)
from vib_twin.errors import ConfigError

ALL_NODES = "/**"  # the node name a -p rule without a NODE: prefix is for
PARAM_FLAGS = ("-p", "--param")
REMAP_FLAGS = ("-r", "--remap")
PARAMS_FILE_FLAG = "--params-file"
# the rcl flags that take the next argument (the others stand alone)
OPERAND_FLAGS = frozenset(
    {*PARAM_FLAGS, *REMAP_FLAGS, PARAMS_FILE_FLAG, "-e", "--enclave", "--log-level",
     "--log-config-file", "--log-file-name"}
)  # fmt: skip
TOPIC_PARAMETERS = ("_topic", "_topics")  # a parameter named so holds topic names
# what rclpy raises on arguments rcl refuses (in rclpy.init or creating the node)
ROS_ARGUMENT_ERRORS: tuple[type[BaseException], ...] = (
    rclpy_implementation.RCLError,
    rclpy_implementation.UnknownROSArgsError,
    NameValidationException,
)


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the node's own arguments, the ``--ros-args ... [--]`` sections) of a command line.

    Not rclpy's ``remove_ros_args``: rcl also takes a bare ``OLD:=NEW`` outside
    ``--ros-args`` as a (deprecated) remap rule, which would swallow ``--remap`` values.
    """
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == "--ros-args":
            inside = True
            ros.append(arg)
        elif inside and arg == "--":
            inside = False
        elif inside:
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros


@dataclass(frozen=True)
class Setting:
    """What one ``-p`` rule or one ``--params-file`` sets: (node name as written, e.g.
    ``/**`` or ``cab_seat_sim``, its parameters with dotted names) per section."""

    source: str  # "-p" or the file's path, as messages name it
    sections: tuple[tuple[str, dict[str, Any]], ...]
    from_file: bool


@dataclass(frozen=True)
class RosArgs:
    node: str  # the node's fully qualified name after -r __node:= / __ns:= remaps
    settings: tuple[Setting, ...]  # in the order given

    def value(self, name: str) -> Any:
        """The value rcl gives the node's parameter ``name`` (None if nothing sets it)."""
        merged, _ = node_values(
            (s for setting in self.settings for s in setting.sections), self.node
        )
        return merged.get(name)


def read_ros_args(ros: Sequence[str], node_name: str) -> RosArgs:
    """``ros`` (the ``--ros-args`` sections, as :func:`split_ros_args` gives them) for the
    node created as ``node_name``. ConfigError, naming the rule or the file, for what rcl
    would refuse to parse: a ``-p`` rule without ``NAME:=VALUE`` or whose value is no YAML
    value, a params file that cannot be read or is malformed (its line)."""
    settings: list[Setting] = []
    remaps: list[tuple[str, str, str, str]] = []  # (node it is for or "", __node/__ns, value, rule)
    args = [a for a in ros if a != "--ros-args"]
    i = 0
    while i < len(args):
        flag = args[i]
        i += 1
        if flag not in OPERAND_FLAGS:
            continue  # a flag of its own, or one rcl refuses (one_ros_error_line)
        if i == len(args):
            raise ConfigError(f"--ros-args {flag}: nothing follows it (see --help)")
        operand = args[i]
        i += 1
        if flag in PARAM_FLAGS:
            settings.append(_param_rule(flag, operand))
        elif flag == PARAMS_FILE_FLAG:
            settings.append(Setting(operand, tuple(params_sections(Path(operand))), True))
        elif flag in REMAP_FLAGS:
            rule, sep, new = operand.partition(":=")
            scope, _, key = rule.rpartition(":")
            if sep and key in ("__node", "__name", "__ns"):
                remaps.append(
                    (scope, "__ns" if key == "__ns" else "__node", new, f"{flag} {operand}")
                )
    # the first rule that applies wins (a __ns rule may name the node by its new name)
    name, namespace = node_name, "/"
    for scope, key, value, rule in remaps:
        if key == "__node" and scope in ("", node_name):
            _check_name(validate_node_name, value, rule, "node name")
            name = value
            break
    for scope, key, value, rule in remaps:
        if key == "__ns" and scope in ("", node_name, name):
            _check_name(validate_namespace, value, rule, "namespace")
            namespace = value
            break
    return RosArgs(f"{namespace.rstrip('/')}/{name}", tuple(settings))


def _check_name(validate: Callable[[str], object], name: str, rule: str, what: str) -> None:
    try:
        validate(name)
    except NameValidationException as exc:
        raise ConfigError(
            f"{rule}: {shown(name)} is not a valid ROS {what} ({_reason(exc)})"
        ) from None


def _param_rule(flag: str, operand: str) -> Setting:
    rule, sep, text = operand.partition(":=")
    scope, _, name = rule.rpartition(":")
    source = f"{flag} {shown(operand)}"
    if not sep or not name:
        raise ConfigError(f"{source}: expected NAME:=VALUE (a YAML value, e.g. -p rate_hz:=500.0)")
    if not text.strip():
        raise ConfigError(f"{source}: no value after ':=' (an empty string is -p {name}:=\"''\")")
    value = read_value(text, source)
    if isinstance(value, dict):
        raise ConfigError(
            f"{source}: a mapping is not a parameter value; give each as {name}.KEY:=VALUE"
        )
    check_ros_value(name, value, source)
    return Setting(flag, ((scope or ALL_NODES, {name: value}),), False)


def check_ros_args(ros: Sequence[str], node_name: str, schema: Schema | None) -> None:
    """Refuse (ConfigError, one line) what the node's ``--ros-args`` set that the node would
    drop, or that ``vib-twin --config/--set`` would refuse, with the words of its schema
    check; every ``-p`` rule and every params-file section that applies to the node is
    checked (a file with no such section is refused), and topic names by ROS's rules. A
    node without a schema (``options``) takes only ROS's own parameters."""
    args = read_ros_args(ros, node_name)
    for setting in args.settings:
        if setting.from_file:
            values = node_parameters(Path(setting.source), setting.sections, args.node)
        else:
            applying, _ = node_values(setting.sections, args.node)
            values = without_ros_parameters(applying, setting.source)
        if schema is None:
            if values:
                raise ConfigError(
                    f"{setting.source}: {node_name} takes no ROS parameters ({', '.join(values)}); "
                    f"its options are command-line arguments (see {node_name} --help)"
                )
            continue
        check_topic_parameters(schema.check(values, setting.source), setting.source, args.node)


def check_topic_parameters(values: dict[str, ParameterValue], source: str, node: str) -> None:
    """Every topic name in the parameters of ``values`` named ``*_topic(s)`` is valid."""
    for key, value in values.items():
        if key.endswith(TOPIC_PARAMETERS):
            for topic in value if isinstance(value, list) else [value]:
                topic_name(str(topic), f"{source}: {key}", node)


def topic_name(topic: str, what: str, node: str) -> str:
    """``topic``'s fully qualified name as node ``node`` (fully qualified) would use it:
    ``seat/imu`` is ``/seat/imu`` in the root namespace. ConfigError ``WHAT: topic 'X' is
    not a valid ROS topic name (why)`` if ROS refuses the name (rclpy's validators)."""
    namespace, _, name = node.rpartition("/")
    try:
        validate_topic_name(topic)
        full = str(expand_topic_name(topic, name, namespace or "/"))
        validate_full_topic_name(full)
    except (InvalidTopicNameException, ValueError) as exc:
        raise ConfigError(
            f"{what}: topic {shown(topic)} is not a valid ROS topic name ({_reason(exc)})"
        ) from None
    return full


def _reason(exc: BaseException) -> str:
    """Why rclpy refused a name: its message's first line, without the name or a caret."""
    return ros_error_text(exc).splitlines()[0].split(": ", 1)[-1].rstrip(":")


def ros_parameter(argv: Sequence[str], node_name: str, name: str) -> Any:
    """What the ``--ros-args`` of ``argv`` set parameter ``name`` of node ``node_name`` to
    (None if nothing): for a choice made before the node exists (a probe node would be one
    more node on the graph); the node declares and checks the value again.

    rcl's rules (test_node_help.py checks them against rclpy): ``-p [NODE:]NAME:=VALUE``
    and the sections of each ``--params-file`` set a value per node name (``/**`` without
    one), the last setting winning; the node then applies the names that match it
    (:func:`vib_twin.config.node_matches`, its name after ``__node``/``__ns`` remaps) in
    the order each name first appeared."""
    return read_ros_args(split_ros_args(argv)[1], node_name).value(name)


_RCL_SOURCE = re.compile(r",? at /?[\w./-]+\.(?:c|cpp):\d+")


def ros_error_text(exc: BaseException) -> str:
    """rcl's message without its source locations (``, at /project/src/parse.c:782``)."""
    return _RCL_SOURCE.sub("", str(exc)).strip()


def one_ros_error_line(exc: BaseException) -> str:
    """The one line for what rcl or rclpy refused at start-up (:data:`ROS_ARGUMENT_ERRORS`:
    arguments, an environment variable such as ROS_DOMAIN_ID)."""
    text = " ".join(ros_error_text(exc).split())
    if isinstance(exc, rclpy_implementation.UnknownROSArgsError):
        return f"--ros-args: unknown ROS arguments {text} (see --help)"
    return f"ROS 2 refused to start: {text}"
