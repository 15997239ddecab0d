"""Reading vib_twin bags into arrays (streaming, one topic at a time), and saying what is
wrong with a bag that cannot be read.

rosbags takes a bag's files and topics from its ``metadata.yaml`` alone: a file or a topic the
metadata does not list (a recorder stopped before rewriting it) would be skipped without a
word. So before a bag is opened, :func:`check_bag` opens each of its files once and compares
what they hold with the metadata; a file cut short (a writer killed: no MCAP footer) is named
and ``vib-twin bag reindex`` pointed to. Every error names the bag, and where it applies the
file, the topic and the message index (counted from 0 in bag order, per topic).
"""

from __future__ import annotations

import re
from collections.abc import Collection, Generator, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader as StorageFileReader

from vib_twin.bag import chunk_crc
from vib_twin.bag.cdr import CdrLayout, imu_layout, joint_state_layout
from vib_twin.bag.errors import BagError
from vib_twin.bag.writer import typestore
from vib_twin.errors import VibTwinError
from vib_twin.models.linear import FloatArray
from vib_twin.ros_interface import message_class

CONFIG_TOPIC = "/vib_twin/config"
METADATA_FILE = "metadata.yaml"
STORAGE_SUFFIXES = (".mcap", ".db3")
IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"
IMU_FIELDS = ("orientation", "angular_velocity", "linear_acceleration")
# libyaml's parser where PyYAML has it: every open of a bag reads its metadata.yaml
_YAML_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_IMU_WIDTHS = {"orientation": 4, "angular_velocity": 3, "linear_acceleration": 3}


@dataclass(frozen=True)
class ImuSeries:
    """One Imu topic. A field left out of ``read_imu(..., fields=)`` is empty, (0, width)."""

    stamp_ns: NDArray[np.int64]
    orientation: FloatArray  # (N, 4) x, y, z, w
    angular_velocity: FloatArray  # (N, 3) rad/s
    linear_acceleration: FloatArray  # (N, 3) m/s^2, specific force incl. gravity


@dataclass(frozen=True)
class JointStateSeries:
    stamp_ns: NDArray[np.int64]
    names: tuple[str, ...]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray  # (N, 0) where the messages carry no effort


# --------------------------------------------------------------------------- bag checks


@dataclass(frozen=True)
class StorageFile:
    name: str
    counts: dict[str, int]  # topic -> messages in this file
    types: dict[str, str]  # topic -> message type


@dataclass(frozen=True)
class CheckedBag:
    """A bag whose metadata agrees with its files: the files in reading order."""

    path: Path
    files: tuple[StorageFile, ...]
    probed: bool = True  # False: whole-file compression, the files' contents are not known

    def paths(self) -> list[Path]:
        """The storage files, in reading order."""
        if self.path.is_file():
            return [self.path]
        return [self.path / f.name for f in self.files]

    def count(self, topic: str) -> int:
        return sum(f.counts.get(topic, 0) for f in self.files)

    def file_of(self, topic: str, index: int) -> str:
        """The file holding message ``index`` of ``topic`` (rosbags reads file by file)."""
        for f in self.files:
            n = f.counts.get(topic, 0)
            if index < n:
                return f.name
            index -= n
        return self.files[-1].name if self.files else "?"

    def where(self, topic: str, index: int) -> str:
        return f"bag {self.path}: {topic} message {index} ({self.file_of(topic, index)})"

    def reading(self, read: dict[str, int], topics: Collection[str]) -> str:
        """The file being read once ``read`` messages of each topic are: the first one still
        holding an unread message of one of ``topics``."""
        done = dict.fromkeys(topics, 0)
        for f in self.files:
            for topic in done:
                done[topic] += f.counts.get(topic, 0)
            if any(done[t] > read.get(t, 0) for t in done):
                return f.name
        return self.files[-1].name if self.files else "?"


def _one_line(exc: BaseException) -> str:
    """An exception's text on one line, without the C++ source location rclpy appends."""
    text = re.sub(r"\s+", " ", str(exc)).strip() or type(exc).__name__
    return re.sub(r",? at /\S+:\d+\.?$", "", text)


def _yaml_reason(exc: Exception) -> str:
    """A YAML error as "what, line L column C" (PyYAML's own text spans several lines)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if isinstance(exc, yaml.YAMLError) and mark is not None and problem:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    return _one_line(exc)


def _reindex_hint(bag: Path) -> str:
    return f"`vib-twin bag reindex {bag}`"


def _read_metadata(bag: Path) -> dict[str, Any]:
    path = bag / METADATA_FILE
    storage_files = sorted(p.name for p in bag.iterdir() if p.suffix in STORAGE_SUFFIXES)
    if not path.exists():
        if not storage_files:
            raise BagError(
                f"bag {bag} is not a bag: it has no {METADATA_FILE} and no .mcap or .db3 file"
            )
        raise BagError(
            f"bag {bag} has no {METADATA_FILE} (its writer was stopped before writing it?); "
            f"rebuild it from {', '.join(storage_files)} with {_reindex_hint(bag)}"
        )
    try:
        doc = yaml.load(path.read_text(encoding="utf8"), Loader=_YAML_LOADER)
    except (OSError, UnicodeError, yaml.YAMLError) as exc:
        raise BagError(
            f"bag {bag}: {METADATA_FILE} cannot be read ({_yaml_reason(exc)}); rebuild it "
            f"with {_reindex_hint(bag)}"
        ) from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    lists = ("relative_file_paths", "topics_with_message_count")
    bad = [k for k in (*lists, "storage_identifier") if not isinstance(info, dict) or k not in info]
    bad += [k for k in lists if not bad and not isinstance(info[k], list)]  # type: ignore[index]
    if bad:
        raise BagError(
            f"bag {bag}: {METADATA_FILE} is not a rosbag2 description (no list "
            f"rosbag2_bagfile_information.{bad[0]}); rebuild it with {_reindex_hint(bag)}"
        )
    assert isinstance(info, dict)
    return info


def _probe(bag: Path, file: Path) -> StorageFile:
    """Open one storage file on its own: its topics, types and message counts."""
    try:
        storage = StorageFileReader(file)
        storage.open()
    except Exception as exc:  # rosbags raises several types on damaged files
        why = " (a writer killed before closing it leaves no footer)"
        raise BagError(
            f"bag {bag}: {file.name} is cut short or damaged: {_one_line(exc).rstrip('.')}"
            f"{why if file.suffix == '.mcap' else ''}; recover its complete messages with "
            f"{_reindex_hint(bag)}"
        ) from None
    try:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for c in storage.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            types.setdefault(c.topic, c.msgtype)
        return StorageFile(file.name, counts, types)
    finally:
        storage.close()


def _compare(bag: Path, info: dict[str, Any], files: Sequence[StorageFile]) -> None:
    """metadata.yaml must list what the files hold: rosbags reads only what it lists."""
    listed: dict[str, tuple[str, int]] = {}
    for entry in info["topics_with_message_count"]:
        fields = entry if isinstance(entry, dict) else {}
        meta = fields.get("topic_metadata")
        meta = meta if isinstance(meta, dict) else {}
        name, msgtype, count = meta.get("name"), meta.get("type"), fields.get("message_count")
        if not isinstance(name, str) or not isinstance(count, int):
            raise BagError(
                f"bag {bag}: {METADATA_FILE} has a topic entry without name or "
                f"message_count ({entry!r}); rebuild it with {_reindex_hint(bag)}"
            )
        old = listed.get(name, (str(msgtype), 0))
        listed[name] = (old[0], old[1] + count)
    held: dict[str, tuple[str, int]] = {}
    for f in files:
        for topic, n in f.counts.items():
            old = held.get(topic, (f.types[topic], 0))
            held[topic] = (old[0], old[1] + n)
    stale = f"{METADATA_FILE} is stale"
    fix = f"rebuild it with {_reindex_hint(bag)}"
    for topic, (msgtype, n) in held.items():
        if topic not in listed:
            raise BagError(
                f"bag {bag}: {stale}: it does not list {topic} ({msgtype}, {n} messages in "
                f"the files), which would be skipped; {fix}"
            )
        if listed[topic][1] != n:
            raise BagError(
                f"bag {bag}: {stale}: it counts {listed[topic][1]} {topic} messages, the "
                f"files hold {n}; {fix}"
            )
        if listed[topic][0] != msgtype:
            raise BagError(
                f"bag {bag}: {stale}: it lists {topic} as {listed[topic][0]}, the files hold "
                f"{msgtype}; {fix}"
            )
    for topic, (_, n) in listed.items():
        if n and topic not in held:
            raise BagError(
                f"bag {bag}: {stale}: it counts {n} {topic} messages, the files hold none; {fix}"
            )


_CHECKED: dict[tuple[Any, ...], CheckedBag] = {}


def check_bag(bag: Path) -> CheckedBag:
    """The bag's storage files in reading order, after checking them against its metadata.

    A bag is a directory with ``metadata.yaml`` and the storage files it lists (or one
    ``.mcap`` / ``.db3`` file). BagError, naming the bag and file and saying what to do, when
    the bag is missing, its metadata missing, unreadable or stale (a file or topic it does not
    list, other counts than the files), or a file cannot be opened (cut short, not MCAP).
    """
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"bag {bag} does not exist")
    info: dict[str, Any] | None = None
    if bag.is_file():
        if bag.suffix not in STORAGE_SUFFIXES:
            raise BagError(
                f"bag {bag} is a file, not a bag: give the bag directory (with "
                f"{METADATA_FILE}) or one .mcap or .db3 file"
            )
        listing = [bag]
    else:
        info = _read_metadata(bag)
        listing = _listed_files(bag, info)
    key = (
        str(bag.resolve()),
        *((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in listing),
        (bag / METADATA_FILE).stat().st_mtime_ns if info is not None else 0,
    )
    if key not in _CHECKED:
        if info is not None and str(info.get("compression_mode", "")).lower() == "file":
            # whole-file compression: rosbags decompresses the files itself; no per-file look
            checked = CheckedBag(bag, tuple(StorageFile(p.name, {}, {}) for p in listing), False)
        else:
            files = [_probe(bag, p) for p in listing]
            if info is not None:
                _compare(bag, info, files)
            checked = CheckedBag(bag, tuple(files))
        _CHECKED.clear()  # the last bag is enough: an analysis opens one bag several times
        _CHECKED[key] = checked
    return _CHECKED[key]


def _listed_files(bag: Path, info: dict[str, Any]) -> list[Path]:
    """The files metadata.yaml lists, all present, and no other storage file beside them."""
    listing = [bag / Path(str(p)).name for p in info["relative_file_paths"]]
    missing = [p.name for p in listing if not p.exists()]
    if missing:
        raise BagError(
            f"bag {bag}: {METADATA_FILE} lists {', '.join(missing)}, which "
            f"{'does' if len(missing) == 1 else 'do'} not exist; {_reindex_hint(bag)} "
            "rebuilds it from the files there are"
        )
    unlisted = sorted(
        p.name for p in bag.iterdir() if p.suffix in STORAGE_SUFFIXES and p not in listing
    )
    if unlisted:
        raise BagError(
            f"bag {bag}: {METADATA_FILE} is stale: it does not list {', '.join(unlisted)}, "
            f"whose messages would be skipped; rebuild it with {_reindex_hint(bag)}"
        )
    return listing


class CheckedReader(AnyReader):
    """rosbags' reader of a checked bag whose message stream, should a file turn out to be
    damaged mid-way, fails with a BagError, not rosbags' own exception: a chunk that fails
    its CRC (rosbags checks it) or does not decompress is named by file and offset, other
    damage by the file and the last message read whole."""

    def __init__(self, checked: CheckedBag) -> None:
        super().__init__([checked.path], default_typestore=typestore())
        self.checked = checked

    def messages(
        self,
        connections: Collection[Connection] = (),
        start: int | None = None,
        stop: int | None = None,
    ) -> Generator[tuple[Connection, int, bytes], None, None]:
        read: dict[str, int] = {}
        stream = super().messages(connections=connections, start=start, stop=stop)
        while True:
            try:
                conn, t, raw = next(stream)
            except StopIteration:
                return
            except Exception as exc:  # rosbags, zstd and struct errors alike
                raise self._damaged(read, connections, exc) from None
            read[conn.topic] = read.get(conn.topic, 0) + 1
            yield conn, t, raw

    def _damaged(
        self, read: dict[str, int], connections: Collection[Connection], exc: Exception
    ) -> BagError:
        # rosbags names no chunk: find the one that fails its CRC or does not decompress
        found = chunk_crc.first_fault(self.checked.paths())
        if found is not None:
            return BagError(chunk_crc.fault_message(self.checked.path, found[0].name, found[1]))
        topics = {c.topic for c in connections or self.connections}
        last = [f"{topic} message {n - 1}" for topic, n in read.items() if n]
        after = f" after {', '.join(last)}" if last else " before its first message"
        return BagError(
            f"bag {self.checked.path}: {self.checked.reading(read, topics)} is damaged: "
            f"reading stopped{after} ({_one_line(exc)}); its data fails the file's own "
            "checks: copy the file again from where it was recorded"
        )


def _open(bag: Path) -> CheckedReader:
    """An open rosbags reader of a checked bag (see :func:`check_bag`)."""
    return _open_checked(check_bag(bag))


def _open_checked(checked: CheckedBag) -> CheckedReader:
    try:
        reader = CheckedReader(checked)
        reader.open()
    except Exception as exc:  # rosbags raises several types on bad bags
        raise BagError(f"bag {checked.path} cannot be read: {_one_line(exc)}") from None
    return reader


def _connections(checked: CheckedBag, reader: AnyReader, wanted: Collection[str]) -> list[Any]:
    conns = [c for c in reader.connections if c.topic in wanted]
    missing = sorted(set(wanted) - {c.topic for c in conns})
    if missing:
        have = sorted({c.topic for c in reader.connections})
        raise BagError(f"bag {checked.path} has no topic {missing[0]}; it has {have}")
    return conns


def _indexed(
    reader: AnyReader, conns: Sequence[Connection]
) -> Iterator[tuple[Connection, int, bytes, int]]:
    """(connection, bag time ns, raw bytes, index in its topic), in bag order."""
    index: dict[str, int] = {}
    for conn, t, raw in reader.messages(connections=conns):
        i = index.get(conn.topic, 0)
        index[conn.topic] = i + 1
        yield conn, t, raw, i


def topics(bag: Path) -> dict[str, tuple[str, int]]:
    """topic -> (message type, count), as the files hold them."""
    checked = check_bag(bag)
    if checked.probed:  # known from the check: no need to open the bag again
        return {
            topic: (msgtype, checked.count(topic))
            for f in checked.files
            for topic, msgtype in f.types.items()
        }
    reader = _open_checked(checked)
    try:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    finally:
        reader.close()


def _message_class(checked: CheckedBag, topic: str, msgtype: str) -> Any:
    try:
        return message_class(msgtype)
    except VibTwinError:
        raise BagError(
            f"bag {checked.path}: {topic} is {msgtype}, a message type not available in this "
            "ROS 2 installation; it cannot be decoded here"
        ) from None


def _decode(raw: bytes, cls: Any, msgtype: str, checked: CheckedBag, topic: str, i: int) -> Any:
    """Message ``i`` of ``topic``, decoded by rclpy; BagError naming it if it cannot be."""
    try:
        return deserialize_message(raw, cls)
    except Exception as exc:  # rclpy raises RMWError and others on bad bytes
        raise BagError(
            f"{checked.where(topic, i)}: cannot be decoded as {msgtype}: {_one_line(exc)}"
        ) from None


def messages(bag: Path, topic: str) -> Iterator[tuple[int, Any]]:
    """(bag timestamp ns, decoded message) of one topic, in bag order."""
    checked = check_bag(bag)
    reader = _open_checked(checked)
    try:
        conns = _connections(checked, reader, [topic])
        # rclpy's own deserialiser: rosbags' is stricter than the ROS middleware and
        # refuses the trailing alignment bytes rmw_fastrtps writes after some messages.
        msgtype = conns[0].msgtype
        cls = _message_class(checked, topic, msgtype)
        for _, t, raw, i in _indexed(reader, conns):
            yield t, _decode(bytes(raw), cls, msgtype, checked, topic, i)
    finally:
        reader.close()


def raw_messages(bag: Path, wanted: Sequence[str]) -> Iterator[tuple[str, str, bytes]]:
    """(topic, message type, CDR bytes) of the wanted topics in bag order, one pass."""
    checked = check_bag(bag)
    reader = _open_checked(checked)
    try:
        for conn, _, raw, _ in _indexed(reader, _connections(checked, reader, wanted)):
            yield conn.topic, conn.msgtype, raw
    finally:
        reader.close()


# --------------------------------------------------------------------------- decoding

CHUNK = 16_384  # raw messages decoded at once: bounds the raw bytes held in memory
NS_PER_S = 1_000_000_000


class _TopicRows:
    """One Imu or JointState topic's messages as rows of its CDR layout (:mod:`cdr`),
    copied straight into preallocated columns of the fields asked for.

    The layout (frame id, joint names, array lengths) is the first message's. A chunk of
    messages that all have it (the same constant bytes; rmw_fastrtps may append alignment
    bytes) is viewed as a structured array at once, with no per-message decoding; any other
    chunk is decoded message by message into the same rows, so every valid bag reads.
    Each column is allocated once for the topic's message count in the files and
    filled chunk by chunk: the memory of the wanted values, not of the messages.
    """

    def __init__(
        self, checked: CheckedBag, topic: str, msgtype: str, fields: Collection[str] | None
    ) -> None:
        if msgtype not in (IMU, JOINT_STATE):
            raise BagError(f"bag {checked.path}: {topic} is {msgtype}, not {IMU} or {JOINT_STATE}")
        self.checked, self.topic, self.msgtype = checked, topic, msgtype
        self.cls = message_class(msgtype)
        self.expected = max(checked.count(topic), 1)
        self.fields = fields
        self.layout: CdrLayout | None = None
        self.names: tuple[str, ...] = ()
        self.pending: list[bytes] = []
        self.columns: dict[str, NDArray[Any]] = {}  # stamp_ns (N,), fields (N, width)
        self.count = 0

    def where(self, index: int) -> str:
        return self.checked.where(self.topic, index)

    def _decode(self, raw: bytes, index: int) -> Any:
        return _decode(raw, self.cls, self.msgtype, self.checked, self.topic, index)

    def add(self, raw: bytes) -> None:
        if self.layout is None:
            self._take_layout(self._decode(raw, 0))
        self.pending.append(raw)
        if len(self.pending) >= CHUNK:
            self._flush()

    def column(self, name: str) -> NDArray[Any] | None:
        """One column over every message in bag order: ``stamp_ns`` (int64) or a value
        field (N, width); None when the topic has no message or no such field read."""
        self._flush()
        values = self.columns.get(name)
        if values is None:
            return None
        if values.shape[0] != self.count:  # fewer messages than expected: give back the rest
            values.resize((self.count, *values.shape[1:]), refcheck=False)
        return values

    def _take_layout(self, m: Any) -> None:
        if self.msgtype == IMU:
            self.layout = imu_layout(m.header.frame_id)
        else:
            self.names = tuple(m.name)
            self.layout = joint_state_layout(
                self.names, len(m.position), len(m.velocity), len(m.effort), m.header.frame_id
            )
        varying = np.zeros(self.layout.size, dtype=np.bool_)
        for name in self.layout.dtype.names or ():
            field = self.layout.dtype.fields[name]  # type: ignore[index]
            varying[field[1] : field[1] + field[0].itemsize] = True
            if name in ("sec", "nanosec") or name.endswith("_covariance"):
                continue  # a row also holds covariances: only the stamps and values are kept
            if self.fields is None or name in self.fields:
                width = int(np.prod(field[0].shape, dtype=np.int64))
                self.columns[name] = np.empty((self.expected, width), dtype=np.float64)
        self.columns["stamp_ns"] = np.empty(self.expected, dtype=np.int64)
        self.constant = ~(varying | self.layout.padding)

    def _reserve(self, n: int) -> None:
        """Room for ``n`` more rows; grows only when the files held more than expected."""
        need = self.count + n
        capacity = self.columns["stamp_ns"].shape[0]
        if need > capacity:
            capacity = max(need, capacity + capacity // 2)
            for values in self.columns.values():
                values.resize((capacity, *values.shape[1:]), refcheck=False)

    def _flush(self) -> None:
        if not self.pending or self.layout is None:
            return
        raws, self.pending = self.pending, []
        size = self.layout.size
        rows = None
        if all(len(r) >= size for r in raws):
            same_size = all(len(r) == size for r in raws)
            joined = b"".join(raws) if same_size else b"".join(r[:size] for r in raws)
            candidate = np.frombuffer(joined, dtype=self.layout.dtype)
            constant = candidate.view(np.uint8).reshape(len(raws), size)[:, self.constant]
            if np.all(constant == self.layout.template[self.constant]):
                rows = candidate
        if rows is None:
            rows = self._one_by_one(raws)
        n = len(raws)
        self._reserve(n)
        start, stop = self.count, self.count + n
        stamps = self.columns["stamp_ns"][start:stop]
        stamps[:] = rows["sec"]
        stamps *= NS_PER_S
        stamps += rows["nanosec"]
        for name, values in self.columns.items():
            if name != "stamp_ns":
                values[start:stop] = rows[name].reshape(n, -1)
        self.count = stop

    def _one_by_one(self, raws: list[bytes]) -> NDArray[np.void]:
        assert self.layout is not None  # set by the first message
        rows = self.layout.empty(len(raws))
        for i, raw in enumerate(raws):
            index = self.count + i
            m = self._decode(raw, index)
            rows[i]["sec"], rows[i]["nanosec"] = m.header.stamp.sec, m.header.stamp.nanosec
            if self.msgtype == IMU:
                o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
                rows[i]["orientation"] = (o.x, o.y, o.z, o.w)
                rows[i]["angular_velocity"] = (w.x, w.y, w.z)
                rows[i]["linear_acceleration"] = (a.x, a.y, a.z)
                continue
            if tuple(m.name) != self.names:
                raise BagError(
                    f"{self.where(index)}: names {list(m.name)}, not {list(self.names)} as "
                    "the first message; a JointState topic must keep its joints"
                )
            for field in ("position", "velocity", "effort"):
                values = np.asarray(getattr(m, field), dtype=float)
                have = self.layout.dtype.fields.get(field)  # type: ignore[union-attr]
                width = 0 if have is None else have[0].shape[0]
                if values.size != width:
                    raise BagError(
                        f"{self.where(index)}: {values.size} {field} values, the first "
                        f"message has {width}"
                    )
                if width:
                    rows[i][field] = values
        return rows


def _column(decoder: _TopicRows | None, name: str, width: int) -> NDArray[Any]:
    """A decoded column, or an empty one of ``width`` (stamps: 1-D) for a topic without
    messages or a field not read; a JointState field its messages do not carry is (N, 0)."""
    if name == "stamp_ns":
        stamps = None if decoder is None else decoder.column(name)
        return np.zeros(0, dtype=np.int64) if stamps is None else stamps
    values = None if decoder is None else decoder.column(name)
    if values is not None:
        return values
    n = 0 if decoder is None else decoder.count
    not_read = decoder is not None and decoder.fields is not None and name not in decoder.fields
    return np.zeros((0, width) if n == 0 or not_read else (n, 0))


def read_topic_rows(
    bag: Path, topics: Sequence[str], fields: Collection[str] | None = None
) -> dict[str, _TopicRows]:
    """Several Imu/JointState topics in one pass over the bag; only ``fields`` (value
    field names, e.g. ``linear_acceleration``; None: all) are kept, with the stamps."""
    checked = check_bag(bag)
    reader = _open_checked(checked)
    decoders: dict[str, _TopicRows] = {}
    try:
        conns = _connections(checked, reader, topics)
        for conn, _, raw, _ in _indexed(reader, conns):
            decoder = decoders.get(conn.topic)
            if decoder is None:
                decoder = decoders[conn.topic] = _TopicRows(
                    checked, conn.topic, conn.msgtype, fields
                )
            decoder.add(bytes(raw))
    finally:
        reader.close()
    return decoders


def read_imus(
    bag: Path, topics: Sequence[str], fields: Collection[str] = IMU_FIELDS
) -> dict[str, ImuSeries]:
    """Imu topics of a bag, read in one pass (vectorised decoding); only ``fields`` of
    ``IMU_FIELDS`` are read, the others are left empty."""
    unknown = sorted(set(fields) - set(IMU_FIELDS))
    if unknown:
        raise BagError(f"Imu fields {unknown} do not exist; the fields are {list(IMU_FIELDS)}")
    decoders = read_topic_rows(bag, topics, fields)
    return {
        topic: ImuSeries(
            _column(decoders.get(topic), "stamp_ns", 0),
            *(_column(decoders.get(topic), f, _IMU_WIDTHS[f]) for f in IMU_FIELDS),
        )
        for topic in topics
    }


def read_imu(bag: Path, topic: str, fields: Collection[str] = IMU_FIELDS) -> ImuSeries:
    return read_imus(bag, [topic], fields)[topic]


def read_joint_states(bag: Path, topic: str) -> JointStateSeries:
    """Every message of a JointState topic; the joints must stay the same throughout."""
    decoder = read_topic_rows(bag, [topic]).get(topic)
    return JointStateSeries(
        _column(decoder, "stamp_ns", 0),
        decoder.names if decoder is not None else (),
        _column(decoder, "position", 0),
        _column(decoder, "velocity", 0),
        _column(decoder, "effort", 0),
    )


def read_config(bag: Path) -> dict[str, Any] | None:
    """The run description a twin records on /vib_twin/config, if the bag has it."""
    if not topics(bag).get(CONFIG_TOPIC):
        return None
    for _, m in messages(bag, CONFIG_TOPIC):
        try:
            loaded = yaml.load(m.data, Loader=_YAML_LOADER)
        except yaml.YAMLError as exc:
            raise BagError(
                f"{check_bag(bag).where(CONFIG_TOPIC, 0)}: not a YAML run description "
                f"({_one_line(exc)})"
            ) from None
        return loaded if isinstance(loaded, dict) else None
    return None
