"""``metadata.yaml`` of a rosbag2 bag (format version 9), built from per-file descriptions.

A bag is one directory with one or more storage files (split bags: ``NAME_0.mcap``,
``NAME_1.mcap`` ...) and one ``metadata.yaml`` listing them all. The recorder (on every
split and at the end) and ``vib-twin bag reindex`` both write it through :func:`write`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from vib_twin.bag.errors import BagError

METADATA_FILE = "metadata.yaml"
VERSION = 9


@dataclass
class TopicMeta:
    name: str
    msgtype: str  # "sensor_msgs/msg/Imu"
    count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: Any = field(default_factory=list)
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


def from_rosbags(path: Path, doc: dict[str, Any]) -> FileMeta:
    """The description rosbags' Writer wrote for one file (its ``metadata.yaml`` content)."""
    info = doc["rosbag2_bagfile_information"]
    start = int(info["starting_time"]["nanoseconds_since_epoch"])
    topics = [
        TopicMeta(
            name=t["topic_metadata"]["name"],
            msgtype=t["topic_metadata"]["type"],
            count=int(t["message_count"]),
            serialization_format=t["topic_metadata"]["serialization_format"],
            offered_qos_profiles=t["topic_metadata"]["offered_qos_profiles"],
            type_description_hash=t["topic_metadata"].get("type_description_hash", ""),
        )
        for t in info["topics_with_message_count"]
    ]
    return FileMeta(path, start, start + int(info["duration"]["nanoseconds"]), topics)


def document(
    files: list[FileMeta], storage: str, compression_format: str = "", ros_distro: str = "rosbags"
) -> dict[str, Any]:
    """The whole ``metadata.yaml`` document of a bag made of ``files`` (in order).

    ``compression_format`` is only for file/message compression; zstd inside MCAP chunks
    (storage compression) leaves it empty, as rosbag2 does.
    """
    merged: dict[str, TopicMeta] = {}
    for f in files:
        for t in f.topics:
            if t.name in merged:
                merged[t.name].count += t.count
            else:
                merged[t.name] = TopicMeta(
                    t.name,
                    t.msgtype,
                    t.count,
                    t.serialization_format,
                    t.offered_qos_profiles,
                    t.type_description_hash,
                )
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
        "compression_format": compression_format,
        "compression_mode": "file" if compression_format else "",
        "files": [
            {
                "path": f.path.name,
                "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                "duration": {"nanoseconds": max(0, f.end_ns - f.start_ns)},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": None,
        "ros_distro": ros_distro,
    }
    return {"rosbag2_bagfile_information": info}


def write(bag: Path, files: list[FileMeta], storage: str) -> Path:
    """Write (atomically: temporary file, then rename) ``bag/metadata.yaml``."""
    target = Path(bag) / METADATA_FILE
    tmp = target.with_suffix(".yaml.tmp")
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml: same text, ~10x faster
    tmp.write_text(yaml.dump(document(files, storage), Dumper=dumper, sort_keys=False), "utf8")
    tmp.replace(target)
    return target


def read(bag: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of ``bag/metadata.yaml``."""
    path = Path(bag) / METADATA_FILE
    try:
        doc = yaml.safe_load(path.read_text("utf8"))
    except (OSError, yaml.YAMLError) as exc:
        raise BagError(f"bag {bag}: cannot read {path.name}: {exc}") from None
    if not isinstance(doc, dict) or "rosbag2_bagfile_information" not in doc:
        raise BagError(f"bag {bag}: {path.name} has no rosbag2_bagfile_information mapping")
    info = doc["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise BagError(f"bag {bag}: {path.name}: rosbag2_bagfile_information is not a mapping")
    return info
