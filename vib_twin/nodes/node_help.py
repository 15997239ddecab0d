"""``--help`` of every node: its usage, parameters and topics, without starting ROS 2.

One formatter for all: a node states its interface once (:class:`NodeInterface`: the schema
its ROS parameters are checked against, or the argparse parser of its command line, and the
topics it publishes and subscribes to), and :func:`help_text` renders it. Parameters are
shown as the schema has them (name, default, unit, :meth:`ParameterSpec.valid_range`), so
whatever a schema gains is in ``--help`` too.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from vib_twin.config import ParameterSpec, ParameterValue, Schema
from vib_twin.ros_interface import TopicSpec

INDENT = "  "
DETAIL_INDENT = "      "
FLOW_CHARACTERS = set(",[]{}#'\"")


@dataclass(frozen=True)
class NodeTopic:
    """A topic (or service) of a node: its name, or what names it, its type and QoS."""

    name: str  # "/seat/imu", or e.g. "each topic of seat_topics"
    msgtype: str  # "sensor_msgs/msg/Imu", or e.g. "as recorded"
    qos: QoSProfile | None = None
    note: str = ""


@dataclass(frozen=True)
class NodeInterface:
    """What ``EXECUTABLE --help`` prints: a schema node's ROS parameters, or an argparse
    node's options (``options`` builds its parser), and its topics."""

    executable: str  # also the name of its node
    summary: str  # the module docstring: its first paragraph is shown
    publishes: Sequence[NodeTopic] = ()
    subscribes: Sequence[NodeTopic] = ()
    services: Sequence[NodeTopic] = ()
    schema: Schema | None = None
    options: Callable[[], argparse.ArgumentParser] | None = None


def topics_of(specs: Iterable[TopicSpec], names: Collection[str] | None = None) -> list[NodeTopic]:
    """A twin's topic specs (those in ``names``, if given) as help entries."""
    return [NodeTopic(s.name, s.msgtype, s.qos) for s in specs if names is None or s.name in names]


def help_text(node: NodeInterface) -> str:
    parts = [_options_text(node) if node.options is not None else _schema_text(node)]
    for title, topics in (
        ("publishes", node.publishes),
        ("subscribes to", node.subscribes),
        ("services", node.services),
    ):
        if topics:
            parts.append(f"{title}:\n" + "\n".join(_topic_line(t) for t in topics))
    return "\n\n".join(parts) + "\n"


def summary_line(docstring: str) -> str:
    """The first paragraph of a module docstring as one line of plain text."""
    paragraph = docstring.strip().split("\n\n", 1)[0]
    return " ".join(paragraph.replace("``", "").split())


def _schema_text(node: NodeInterface) -> str:
    usage = (
        f"usage: {node.executable} [-h] [--ros-args [-p NAME:=VALUE ...] "
        "[--params-file FILE] [-r OLD:=NEW ...] [--log-level LEVEL]]"
    )
    lines = [usage, "", summary_line(node.summary)]
    if node.schema is not None and node.schema.specs:
        lines += [
            "",
            "parameters (NAME = DEFAULT UNIT, then the valid values; set with "
            "--ros-args -p NAME:=VALUE or --params-file FILE; fixed for the run):",
        ]
        for spec in node.schema.specs.values():
            lines += parameter_lines(spec)
    return "\n".join(lines)


def _options_text(node: NodeInterface) -> str:
    assert node.options is not None
    return (
        node.options().format_help().rstrip()
        + "\n\nROS arguments (--ros-args ... [--], e.g. remapping, --log-level) go to rclpy."
    )


def parameter_lines(spec: ParameterSpec) -> list[str]:
    """``NAME = DEFAULT UNIT`` and, below it, what is valid and what the parameter is."""
    unit = f" {spec.unit}" if spec.unit else ""
    detail = spec.valid_range() + (f"; {spec.description}" if spec.description else "")
    return [f"{INDENT}{spec.name} = {parameter_text(spec.default)}{unit}", DETAIL_INDENT + detail]


def parameter_text(value: ParameterValue) -> str:
    """A value as one writes it after ``-p NAME:=`` (YAML, as ROS 2 reads it)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        # quoted where YAML would read something else: '' (null), 'true', '1.5'
        return value if _reads_back(value) else "'" + value.replace("'", "''") + "'"
    return "[" + ", ".join(parameter_text(v) for v in value) + "]"


def _reads_back(text: str) -> bool:
    if set(text) & FLOW_CHARACTERS:  # they would end or open a flow list item
        return False
    try:
        return bool(yaml.safe_load(text) == text)
    except yaml.YAMLError:
        return False


def describe_qos(qos: QoSProfile) -> str:
    """E.g. ``reliable, volatile, keep last 1000``: what a subscriber must be compatible with."""
    reliability = {
        ReliabilityPolicy.RELIABLE: "reliable",
        ReliabilityPolicy.BEST_EFFORT: "best effort",
    }.get(qos.reliability, "reliability: system default")
    durability = {
        DurabilityPolicy.TRANSIENT_LOCAL: "transient-local",
        DurabilityPolicy.VOLATILE: "volatile",
    }.get(qos.durability, "durability: system default")
    history = "keep all" if qos.history == HistoryPolicy.KEEP_ALL else f"keep last {qos.depth}"
    return f"{reliability}, {durability}, {history}"


def _topic_line(topic: NodeTopic) -> str:
    qos = f" ({describe_qos(topic.qos)})" if topic.qos is not None else ""
    note = f": {topic.note}" if topic.note else ""
    return f"{INDENT}{topic.name} [{topic.msgtype}]{qos}{note}"
