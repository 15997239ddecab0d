"""``metadata.yaml`` of a rosbag2 bag (format version 9), built from per-file descriptions.

A bag is one directory with one or more storage files (split bags: ``NAME_0.mcap``,
``NAME_1.mcap`` ...) and one ``metadata.yaml`` listing them all. The recorder (on every
split and at the end) and ``vib-twin bag reindex`` both write it through :func:`write`.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from vib_twin.bag.errors import BagError, one_line

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

METADATA_FILE = "metadata.yaml"
STORAGE_SUFFIXES = (".mcap", ".db3")
VERSION = 9
# ``custom_data`` key of a bag whose writing stopped before its run or recording ended (an
# exception, a signal, a failed write); its value says why and what the bag holds
CUT_SHORT = "vib_twin.cut_short"
# rmw's infinite duration, as rosbag2 Jazzy writes a policy that has no limit
_INFINITE = {"sec": 9223372036, "nsec": 854775807}
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml: same text, ~10x faster
# libyaml's parser where PyYAML has it: every open of a bag reads its metadata.yaml
YAML_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
QosProfile = dict[str, Any]


def qos_profile(profile: Any) -> QosProfile:
    """An rclpy ``QoSProfile`` as rosbag2 Jazzy lists it in ``offered_qos_profiles``.

    A duration of 0 or a ``system_default`` liveliness (what a node leaves unset) is
    written as what the middleware then offers, infinite and automatic, as a profile read
    from the graph (what the recorder records) shows it."""

    def duration(value: Any) -> dict[str, int]:
        ns = int(value.nanoseconds)
        return (
            dict(_INFINITE)  # a copy each time: YAML would write repeats as aliases
            if ns <= 0 or ns >= 2**63 - 1
            else dict(zip(("sec", "nsec"), divmod(ns, 10**9), strict=True))
        )

    liveliness = profile.liveliness.name.lower()
    return {
        "history": profile.history.name.lower(),
        "depth": int(profile.depth),
        "reliability": profile.reliability.name.lower(),
        "durability": profile.durability.name.lower(),
        "deadline": duration(profile.deadline),
        "lifespan": duration(profile.lifespan),
        "liveliness": "automatic" if liveliness == "system_default" else liveliness,
        "liveliness_lease_duration": duration(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_text(profiles: list[QosProfile]) -> str:
    """``offered_qos_profiles`` as a storage file keeps it (MCAP channel, sqlite3 topic):
    the YAML of the list; '' for none, as rosbag2 writes it."""
    if not profiles:
        return ""
    return _qos_yaml(json.dumps(profiles))


@functools.lru_cache(maxsize=64)
def _qos_yaml(profiles_json: str) -> str:
    """The YAML of profiles (as JSON, to be a cache key): a bag's topics share a few."""
    return yaml.dump(json.loads(profiles_json), Dumper=_DUMPER, sort_keys=False).strip()


@dataclass
class TopicMeta:
    name: str
    msgtype: str  # "sensor_msgs/msg/Imu"
    count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: list[QosProfile] = field(default_factory=list)
    type_description_hash: str = ""


@dataclass
class FileMeta:
    """One storage file of a bag: its topics (in first-seen order) and message times."""

    path: Path
    start_ns: int
    end_ns: int
    topics: list[TopicMeta]

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)


def file_meta(
    path: Path, channels: list[TopicMeta], counts: dict[int, int], start_ns: int, end_ns: int
) -> FileMeta:
    """A storage file whose channels 1, 2 ... are ``channels`` (in order), holding
    ``counts`` messages per channel id between ``start_ns`` and ``end_ns``."""
    timed = sum(counts.values()) > 0
    topics = [replace(t, count=counts[i]) for i, t in enumerate(channels, 1)]
    return FileMeta(path, start_ns if timed else 0, end_ns if timed else 0, topics)


def message_definition(store: Typestore, msgtype: str) -> tuple[str, str]:
    """(encoding, text) of a message type's definition as rosbag2 stores it."""
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return ("ros2idl" if text.startswith("=" * 80 + "\nIDL: ") else "ros2msg"), text


def in_file(meta: FileMeta, storage: str, custom_data: dict[str, str] | None) -> str:
    """The bag's metadata as rosbag2 keeps it inside a storage file too (a reader without
    ``metadata.yaml``): the YAML of its ``rosbag2_bagfile_information``."""
    doc = document([meta], storage, custom_data)
    return yaml.dump(doc["rosbag2_bagfile_information"], Dumper=_DUMPER, sort_keys=False)


def document(
    files: list[FileMeta], storage: str, custom_data: dict[str, str] | None = None
) -> dict[str, Any]:
    """The whole ``metadata.yaml`` document of a bag made of ``files`` (in order)."""
    merged: dict[str, TopicMeta] = {}
    for f in files:
        for t in f.topics:
            if t.name in merged:
                merged[t.name].count += t.count
            else:
                merged[t.name] = replace(t)
    timed = [f for f in files if f.message_count > 0]
    start = min((f.start_ns for f in timed), default=0)
    end = max((f.end_ns for f in timed), default=0)
    info: dict[str, Any] = {
        "version": VERSION,
        "storage_identifier": storage,
        "relative_file_paths": [f.path.name for f in files],
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": t.offered_qos_profiles,
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.count,
            }
            for t in merged.values()
        ],
        # file/message compression only: zstd inside MCAP chunks leaves it empty, as rosbag2
        "compression_format": "",
        "compression_mode": "",
        "files": [
            {
                "path": f.path.name,
                "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                "duration": {"nanoseconds": max(0, f.end_ns - f.start_ns)},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": custom_data or None,
        "ros_distro": "rosbags",
    }
    return {"rosbag2_bagfile_information": info}


def write(
    bag: Path, files: list[FileMeta], storage: str, custom_data: dict[str, str] | None = None
) -> Path:
    """Write (atomically: temporary file, then rename) ``bag/metadata.yaml``."""
    target = Path(bag) / METADATA_FILE
    tmp = target.with_suffix(".yaml.tmp")
    doc = document(files, storage, custom_data)
    tmp.write_text(yaml.dump(doc, Dumper=_DUMPER, sort_keys=False), "utf8")
    tmp.replace(target)
    return target


def cut_short(info: dict[str, Any]) -> str:
    """The cut-short mark in a ``rosbag2_bagfile_information`` mapping ('' if none)."""
    custom = info.get("custom_data")
    return str(custom.get(CUT_SHORT) or "") if isinstance(custom, dict) else ""


def _yaml_reason(exc: Exception) -> str:
    """A YAML error as "what, line L column C" (PyYAML's own text spans several lines)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if isinstance(exc, yaml.YAMLError) and mark is not None and problem:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    return one_line(exc)


def reindex_target(path: Path) -> Path:
    """What ``vib-twin bag reindex`` is given for ``path``: the bag directory a storage file
    belongs to (beside its metadata.yaml), or the path itself (a bag, one file alone)."""
    path = Path(path)
    return path.parent if path.is_file() and (path.parent / METADATA_FILE).exists() else path


def unfinished_journal(db3: Path) -> Path | None:
    """The journal of a transaction an sqlite3 storage file was left in (its writer stopped
    mid-write: the rollback journal or write-ahead log beside it, not empty); None if none.
    Read as it is, such a file mixes uncommitted pages in; SQLite rolls them back when the
    file is opened for writing (``vib-twin bag reindex``)."""
    for suffix in ("-journal", "-wal"):
        journal = db3.with_name(db3.name + suffix)
        if journal.is_file() and journal.stat().st_size > 0:
            return journal
    return None


def reindex_hint(bag: Path) -> str:
    return f"`vib-twin bag reindex {reindex_target(bag)}`"


def rebuild(bag: Path, what: str) -> BagError:
    """What is wrong with the bag's metadata, and how to rebuild it."""
    return BagError(f"bag {bag}: {what}; rebuild it with {reindex_hint(bag)}")


def read(bag: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of ``bag/metadata.yaml``; BagError saying
    what is wrong and how to rebuild it if it does not read as a rosbag2 description."""
    try:
        text = (Path(bag) / METADATA_FILE).read_text(encoding="utf8")
        doc = yaml.load(text, Loader=YAML_LOADER)
    except (OSError, UnicodeError, yaml.YAMLError) as exc:
        raise rebuild(bag, f"{METADATA_FILE} cannot be read ({_yaml_reason(exc)})") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    lists = ("relative_file_paths", "topics_with_message_count")
    bad = [k for k in (*lists, "storage_identifier") if not isinstance(info, dict) or k not in info]
    bad += [k for k in lists if not bad and not isinstance(info[k], list)]  # type: ignore[index]
    if bad:
        raise rebuild(
            bag,
            f"{METADATA_FILE} is not a rosbag2 description (no list "
            f"rosbag2_bagfile_information.{bad[0]})",
        )
    assert isinstance(info, dict)
    return info
