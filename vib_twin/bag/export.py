"""``vib-twin export``: one table per topic (CSV or Parquet), message fields flattened.

Columns:

- ``time [s]``: the bag (log) time of the message in seconds (receive time for live bags,
  the sample time for offline ones), first column of every table;
- nested fields joined by dots (``linear_acceleration.x``), fixed and variable arrays expanded
  as ``orientation_covariance[0]`` ...; ``builtin_interfaces/Time`` fields as one number in
  seconds (``header.stamp [s]``, ``/clock``: ``clock [s]``);
- ``sensor_msgs/JointState``: one column per joint and quantity, named by the joint:
  ``position.cab_z [m]``, ``velocity.cab_roll [rad/s]``, ``effort.pitch [N*m]``; the ``name``
  array is then not repeated as a column;
- SI units in brackets where the message type defines them: Imu ``angular_velocity`` [rad/s]
  and ``linear_acceleration`` [m/s^2] (orientation quaternion and covariances unitless);
  Wrench ``force`` [N] and ``torque`` [N*m]; JointState by the twins' joint naming: a joint
  named ``roll``, ``pitch``, ``yaw`` or ending in ``_roll``/``_pitch``/``_yaw`` is a rotation
  (rad, rad/s, N*m), every other joint of the twins a translation (m, m/s, N).

Files are named after the topic, ``/seat/imu`` -> ``seat__imu.csv`` / ``.parquet``.
"""

from __future__ import annotations

import array
import csv
import math
from collections.abc import Iterable
from enum import StrEnum
from pathlib import Path
from typing import Any

from vib_twin.bag.errors import BagError
from vib_twin.bag.reader import JOINT_STATE, Bag
from vib_twin.errors import VibTwinError
from vib_twin.output_path import OutputWriteError, check_directory, os_reason, staged_directory
from vib_twin.ros_interface import message_class

ANGULAR_SUFFIXES = ("roll", "pitch", "yaw")
FIELD_UNITS = {
    "sensor_msgs/msg/Imu": {"angular_velocity": "rad/s", "linear_acceleration": "m/s^2"},
    "geometry_msgs/msg/WrenchStamped": {"wrench.force": "N", "wrench.torque": "N*m"},
    "geometry_msgs/msg/Wrench": {"force": "N", "torque": "N*m"},
}


class ExportError(BagError):
    """A bag cannot be exported as asked; the message names the bag, topic and value."""


class Format(StrEnum):
    CSV = "csv"
    PARQUET = "parquet"


Table = dict[str, list[Any]]  # column name -> one value per message (None: not in it)


def joint_units(joint: str) -> tuple[str, str, str]:
    """(position, velocity, effort) units of a twin joint, from its name."""
    last = joint.rsplit("_", 1)[-1]
    if last in ANGULAR_SUFFIXES:
        return "rad", "rad/s", "N*m"
    return "m", "m/s", "N"


def _with_unit(name: str, unit: str | None) -> str:
    return f"{name} [{unit}]" if unit else name


def _is_message(value: Any) -> bool:
    return hasattr(value, "get_fields_and_field_types")


def _is_time(value: Any) -> bool:
    return type(value).__name__ in ("Time", "Duration") and hasattr(value, "nanosec")


def _unit_for(path: str, units: dict[str, str]) -> str | None:
    for prefix, unit in units.items():
        if path == prefix or path.startswith(prefix + "."):
            return unit
    return None


def flatten(msg: Any, units: dict[str, str], prefix: str = "") -> dict[str, Any]:
    """Field path -> scalar of one decoded (rclpy) message."""
    out: dict[str, Any] = {}
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        path = f"{prefix}{field}"
        if _is_time(value):
            out[f"{path} [s]"] = int(value.sec) + int(value.nanosec) * 1e-9
        elif _is_message(value):
            out.update(flatten(value, units, path + "."))
        elif isinstance(value, list | tuple | array.array) or hasattr(value, "tolist"):
            items = value.tolist() if hasattr(value, "tolist") else list(value)
            for i, item in enumerate(items):
                if _is_message(item):
                    out.update(flatten(item, units, f"{path}[{i}]."))
                else:
                    out[_with_unit(f"{path}[{i}]", _unit_for(path, units))] = item
        else:
            out[_with_unit(path, _unit_for(path, units))] = value
    return out


def flatten_joint_state(msg: Any, topic: str) -> dict[str, Any]:
    out: dict[str, Any] = {
        "header.stamp [s]": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    }
    names = list(msg.name)
    for k, quantity in enumerate(("position", "velocity", "effort")):
        values = list(getattr(msg, quantity))
        if values and len(values) != len(names):
            raise ExportError(
                f"topic {topic}: JointState with {len(names)} names but {len(values)} "
                f"{quantity} values; cannot name the columns"
            )
        for joint, v in zip(names, values, strict=False):
            out[f"{quantity}.{joint} [{joint_units(joint)[k]}]"] = float(v)
    return out


def topic_table(bag: Bag, topic: str, msgtype: str) -> Table:
    columns: Table = {"time [s]": []}
    units = FIELD_UNITS.get(msgtype, {})
    n = 0
    for stamp_ns, msg in bag.messages(topic):
        flat = flatten_joint_state(msg, topic) if msgtype == JOINT_STATE else flatten(msg, units)
        row = {"time [s]": stamp_ns * 1e-9, **flat}
        for key in row:
            if key not in columns:
                columns[key] = [None] * n  # a field first seen here (a longer array)
        for key, col in columns.items():
            col.append(row.get(key))
        n += 1
    return columns


def file_name(topic: str, fmt: Format) -> str:
    return topic.strip("/").replace("/", "__") + f".{fmt.value}"


def _write_csv(table: Table, path: Path) -> None:
    with path.open("w", newline="", encoding="utf8") as f:
        w = csv.writer(f)
        w.writerow(table)
        for row in zip(*table.values(), strict=True):
            w.writerow(_csv_cell(v) for v in row)


def _csv_cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return v


def _write_parquet(table: Table, path: Path) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ExportError(
            "--format parquet needs pyarrow (pip install -r requirements.txt)"
        ) from None
    pq.write_table(pa.table(table), path)


def _decodable(msgtype: str) -> bool:
    try:
        message_class(msgtype)
    except VibTwinError:
        return False
    return True


def export(
    bag: Path,
    fmt: Format,
    out: Path,
    topics: Iterable[str] | None = None,
    *,
    overwrite: bool = False,
) -> dict[str, Path]:
    """Write one table per topic into ``out``; topic -> written file. An unusable ``out``
    is refused first, existing tables (before anything is written) unless ``overwrite``; so
    is a damaged bag (every chunk is checked when it is opened), not part-way through; a
    write that fails part-way (a full disk) leaves no table."""
    check_directory(Path(out), "--out")  # before reading the bag: a refusal costs nothing
    with Bag(bag) as opened:
        return _export(opened, fmt, Path(out), topics, overwrite)


def _export(
    bag: Bag, fmt: Format, out: Path, topics: Iterable[str] | None, overwrite: bool
) -> dict[str, Path]:
    available = bag.topics
    wanted = list(topics) if topics else sorted(available)
    unknown = [t for t in wanted if t not in available]
    if unknown:
        raise ExportError(f"bag {bag.path} has no topics {unknown}; it has {sorted(available)}")
    undecodable = [t for t in wanted if not _decodable(available[t][0])]
    if undecodable:  # refused before any table is written, not part-way through
        topic = undecodable[0]
        others = [t for t in wanted if t not in undecodable]
        advice = (
            f"export the other topics with --topics {' '.join(others)}"
            if others
            else "no topic asked for can be exported here"
        )
        raise ExportError(
            f"bag {bag.path}: {topic} is {available[topic][0]}, a message type not available "
            f"in this ROS 2 installation; nothing written: {advice}"
        )
    paths = {topic: file_name(topic, fmt) for topic in wanted}
    existing = [out / p for p in paths.values() if (out / p).exists()]
    if existing and not overwrite:
        raise ExportError(
            f"{existing[0]} exists already ({len(existing)} of the {len(paths)} tables); "
            "pass --force to overwrite them, or choose another --out directory"
        )
    for path in existing:
        if not path.is_file():
            raise ExportError(f"{path} exists and is not a file; not overwriting it")
    write = _write_csv if fmt == Format.CSV else _write_parquet
    # every table is written beside --out and moved in once all are: a failure leaves none
    with staged_directory(out, "--out") as stage:
        for topic, name in paths.items():
            try:
                write(topic_table(bag, topic, available[topic][0]), stage / name)
            except OSError as exc:
                raise OutputWriteError(f"cannot write {name} ({os_reason(exc)})") from None
    return {topic: out / name for topic, name in paths.items()}
