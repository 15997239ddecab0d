"""One bag, opened and checked once (:class:`Bag`), and read into arrays one pass at a time.

rosbags takes a bag's files and topics from its ``metadata.yaml`` alone: a file or a topic the
metadata does not list (a recorder stopped before rewriting it) would be skipped without a
word. So opening a :class:`Bag` first opens each of its files on its own and compares what
they hold with the metadata; a file cut short (a writer killed: no MCAP footer) is named and
``vib-twin bag reindex`` pointed to; then every MCAP chunk is read once and its CRC checked
(:mod:`vib_twin.bag.chunk_crc`), so that no pass stops part-way on a damaged chunk. Every
error names the bag, and where it applies the file, the topic and the message index
(counted from 0 in bag order, per topic). A caller that reads a bag several times passes
its Bag: nothing is cached between Bags.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader as StorageFileReader

from vib_twin.bag.cdr import (
    NS_PER_S,
    SAMPLE_LIMITS,
    CdrLayout,
    imu_layout,
    joint_state_layout,
    not_measured,
    unmeasured_sample,
)
from vib_twin.bag.chunk_crc import ChunkTally, check_files
from vib_twin.bag.errors import BagError, one_line
from vib_twin.bag.metadata import (
    METADATA_FILE,
    STORAGE_SUFFIXES,
    YAML_LOADER,
    cut_short,
    rebuild,
    reindex_hint,
    reindex_target,
    unfinished_journal,
)
from vib_twin.bag.metadata import read as read_metadata
from vib_twin.bag.writer import typestore
from vib_twin.errors import VibTwinError
from vib_twin.models.linear import FloatArray
from vib_twin.ros_interface import CONFIG_TOPIC, message_class

IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"
IMU_FIELDS = ("orientation", "angular_velocity", "linear_acceleration")
_IMU_WIDTHS = {"orientation": 4, "angular_velocity": 3, "linear_acceleration": 3}


@dataclass(frozen=True)
class ImuSeries:
    """One Imu topic. A field left out of ``Bag.imus(..., fields=)`` is empty, (0, width)."""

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


@dataclass(frozen=True)
class StorageFile:
    name: str
    counts: dict[str, int]  # topic -> messages in this file
    types: dict[str, str]  # topic -> message type


# --------------------------------------------------------------------------- the checks


def _read_metadata(bag: Path) -> dict[str, Any]:
    storage_files = sorted(p.name for p in bag.iterdir() if p.suffix in STORAGE_SUFFIXES)
    if not (bag / METADATA_FILE).exists():
        if not storage_files:
            raise BagError(
                f"bag {bag} is not a bag: it has no {METADATA_FILE} and no .mcap or .db3 file"
            )
        for name in storage_files:  # a damaged file first: what reindex can do differs
            _probe(bag, bag / name)
        raise BagError(
            f"bag {bag} has no {METADATA_FILE} (its writer was stopped before writing it?); "
            f"rebuild it from {', '.join(storage_files)} with {reindex_hint(bag)}"
        )
    return read_metadata(bag)


def _listed_files(bag: Path, info: dict[str, Any]) -> list[Path]:
    """The files metadata.yaml lists, all present, and no other storage file beside them."""
    listing = [bag / Path(str(p)).name for p in info["relative_file_paths"]]
    missing = [p.name for p in listing if not p.exists()]
    if missing:
        raise BagError(
            f"bag {bag}: {METADATA_FILE} lists {', '.join(missing)}, which "
            f"{'does' if len(missing) == 1 else 'do'} not exist; {reindex_hint(bag)} "
            "rebuilds it from the files there are"
        )
    unlisted = sorted(
        p.name for p in bag.iterdir() if p.suffix in STORAGE_SUFFIXES and p not in listing
    )
    if unlisted:
        raise rebuild(
            bag,
            f"{METADATA_FILE} is stale: it does not list {', '.join(unlisted)}, whose messages "
            "would be skipped",
        )
    return listing


def _probe(bag: Path, file: Path) -> StorageFile:
    """Open one storage file on its own: its topics, types and message counts."""
    journal = unfinished_journal(file) if file.suffix == ".db3" else None
    if journal is not None:  # rosbags would read it as it is, uncommitted pages and all
        raise BagError(
            f"bag {bag}: {file.name} was left in the middle of a transaction ({journal.name} "
            f"beside it: its writer stopped while writing); {reindex_hint(bag)} rolls it back "
            "to its last commit"
        )
    try:
        storage = StorageFileReader(file)
        storage.open()
    except Exception as exc:  # rosbags raises several types on damaged files
        raise _unopened(bag, file, exc) from None
    try:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for c in storage.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            types.setdefault(c.topic, c.msgtype)
        return StorageFile(file.name, counts, types)
    finally:
        storage.close()


def _unopened(bag: Path, file: Path, exc: Exception) -> BagError:
    """Why a storage file does not open, found by the scan ``vib-twin bag reindex`` makes
    (rosbags' own words name no cause: "File end magic is invalid."), and what to do: the
    reindex is advised only where it keeps something, or sets the file aside for the
    others' sake."""
    from vib_twin.bag.reindex import survey  # only here: it loads the mcap library

    try:
        kept, why = survey(file)
    except OSError as error:
        return BagError(f"bag {bag}: {file.name} cannot be read ({error.strerror})")
    if kept and why:
        return BagError(
            f"bag {bag}: {file.name} is cut short or damaged ({why}); recover its {kept} "
            f"complete message{'s' if kept > 1 else ''} with {reindex_hint(bag)}"
        )
    if not why:  # whole to that scan, yet rosbags cannot open it
        return BagError(f"bag {bag}: {file.name} cannot be opened by rosbags ({one_line(exc)})")
    home = reindex_target(bag)
    others = home.is_dir() and any(
        p.suffix in STORAGE_SUFFIXES and p != file and p.is_file() for p in home.iterdir()
    )
    advice = (
        f"{reindex_hint(bag)} sets it aside as {file.name}.damaged and lists the other files"
        if others
        else "nothing in it can be recovered: copy it again from where it was recorded"
    )
    return BagError(f"bag {bag}: {file.name} holds no complete message ({why}); {advice}")


def _compare(bag: Path, info: dict[str, Any], files: Sequence[StorageFile]) -> None:
    """metadata.yaml must list what the files hold: rosbags reads only what it lists."""
    listed: dict[str, tuple[str, int]] = {}
    for entry in info["topics_with_message_count"]:
        fields = entry if isinstance(entry, dict) else {}
        meta = fields.get("topic_metadata")
        meta = meta if isinstance(meta, dict) else {}
        name, msgtype, count = meta.get("name"), meta.get("type"), fields.get("message_count")
        if not isinstance(name, str) or not isinstance(count, int):
            raise rebuild(
                bag, f"{METADATA_FILE} has a topic entry without name or message_count ({entry!r})"
            )
        old = listed.get(name, (str(msgtype), 0))
        listed[name] = (old[0], old[1] + count)
    held: dict[str, tuple[str, int]] = {}
    for f in files:
        for topic, n in f.counts.items():
            old = held.get(topic, (f.types[topic], 0))
            held[topic] = (old[0], old[1] + n)

    def stale(what: str) -> BagError:
        return rebuild(bag, f"{METADATA_FILE} is stale: {what}")

    for topic, (msgtype, n) in held.items():
        if topic not in listed:
            raise stale(
                f"it does not list {topic} ({msgtype}, {n} messages in the files), which "
                "would be skipped"
            )
        if listed[topic][1] != n:
            raise stale(f"it counts {listed[topic][1]} {topic} messages, the files hold {n}")
        if listed[topic][0] != msgtype:
            raise stale(f"it lists {topic} as {listed[topic][0]}, the files hold {msgtype}")
    for topic, (_, n) in listed.items():
        if n and topic not in held:
            raise stale(f"it counts {n} {topic} messages, the files hold none")


# --------------------------------------------------------------------------- the bag


class Bag:
    """A bag, opened and checked once; then its topics, messages (decoded or raw), the IMU
    and JointState series, the recorded config, its files and times. Close it (or use it in
    a ``with`` block) when done.

    A bag is a directory with ``metadata.yaml`` and the storage files it lists (or one
    ``.mcap`` / ``.db3`` file). BagError, naming the bag and file and saying what to do, when
    the bag is missing, its metadata missing, unreadable or stale (a file or topic it does
    not list, other counts than the files), a file cannot be opened (cut short, not MCAP), or
    a chunk fails its CRC or does not decompress.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"bag {self.path} does not exist")
        self.metadata: dict[str, Any] = {}  # rosbag2_bagfile_information; {} for one file
        if self.path.is_file():
            if self.path.suffix not in STORAGE_SUFFIXES:
                raise BagError(
                    f"bag {self.path} is a file, not a bag: give the bag directory (with "
                    f"{METADATA_FILE}) or one .mcap or .db3 file"
                )
            listing = [self.path]
        else:
            self.metadata = _read_metadata(self.path)
            listing = _listed_files(self.path, self.metadata)
        self.paths = tuple(listing)  # the storage files, in reading order
        # whole-file compression: rosbags decompresses the files itself; no per-file look
        self.probed = str(self.metadata.get("compression_mode", "")).lower() != "file"
        if self.probed:
            self.files = tuple(_probe(self.path, p) for p in listing)
            if self.metadata:
                _compare(self.path, self.metadata, self.files)
        else:
            self.files = tuple(StorageFile(p.name, {}, {}) for p in listing)
        self.chunks: ChunkTally = check_files(self.path, listing)
        try:
            self._reader = AnyReader([self.path], default_typestore=typestore())
            self._reader.open()
        except Exception as exc:  # rosbags raises several types on bad bags
            if self.metadata:  # its files opened one by one: rosbags refuses the metadata
                raise rebuild(
                    self.path, f"rosbags cannot read its {METADATA_FILE} ({one_line(exc)})"
                ) from None
            raise BagError(f"bag {self.path} cannot be read: {one_line(exc)}") from None

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ what it holds

    @cached_property
    def topics(self) -> dict[str, tuple[str, int]]:
        """topic -> (message type, count), as the files hold them."""
        if self.probed:
            return {
                t: (msgtype, self.count(t)) for f in self.files for t, msgtype in f.types.items()
            }
        return {c.topic: (c.msgtype, c.msgcount) for c in self._reader.connections}

    @property
    def connections(self) -> list[Connection]:
        """rosbags' connections of the bag (its topics with their offered QoS)."""
        return list(self._reader.connections)

    @property
    def start_ns(self) -> int:
        """Bag time of the first message."""
        return int(self._reader.start_time)

    @property
    def end_ns(self) -> int:
        """Bag time of the last message (``start_ns`` for a bag without messages)."""
        return max(int(self._reader.end_time) - 1, self.start_ns)  # rosbags': last + 1

    @property
    def cut_short(self) -> str:
        """Why the bag's writing stopped before its run or recording ended, as its writer
        marked it in ``custom_data``; '' for a bag written to its end."""
        return cut_short(self.metadata)

    def count(self, topic: str) -> int:
        return sum(f.counts.get(topic, 0) for f in self.files)

    def where(self, topic: str, index: int) -> str:
        """Message ``index`` of ``topic``, named by bag and file (rosbags reads file by file)."""
        name, left = (self.files[-1].name if self.files else "?"), index
        for f in self.files:
            if left < f.counts.get(topic, 0):
                name = f.name
                break
            left -= f.counts.get(topic, 0)
        return f"bag {self.path}: {topic} message {index} ({name})"

    def _reading(self, read: dict[str, int], topics: Collection[str]) -> str:
        """The file being read once ``read`` messages of each topic are: the first one still
        holding an unread message of one of ``topics``."""
        done = dict.fromkeys(topics, 0)
        for f in self.files:
            for topic in done:
                done[topic] += f.counts.get(topic, 0)
            if any(done[t] > read.get(t, 0) for t in done):
                return f.name
        return self.files[-1].name if self.files else "?"

    # ------------------------------------------------------------------ messages

    def raw(
        self, connections: Collection[Connection] = (), start: int | None = None
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """(connection, bag time ns, CDR bytes) of ``connections`` (all: empty) in bag order,
        from bag time ``start``. A file damaged past its chunks' checks (a record that does
        not parse) stops it with a BagError naming the file and the last message read."""
        read: dict[str, int] = {}
        stream = self._reader.messages(connections=connections, start=start)
        while True:
            try:
                conn, t, raw = next(stream)
            except StopIteration:
                return
            except Exception as exc:  # rosbags, zstd and struct errors alike
                topics = {c.topic for c in connections or self._reader.connections}
                last = [f"{topic} message {n - 1}" for topic, n in read.items() if n]
                after = f" after {', '.join(last)}" if last else " before its first message"
                raise BagError(
                    f"bag {self.path}: {self._reading(read, topics)} is damaged: reading "
                    f"stopped{after} ({one_line(exc)}); its data fails the file's own "
                    "checks: copy the file again from where it was recorded"
                ) from None
            read[conn.topic] = read.get(conn.topic, 0) + 1
            yield conn, t, raw

    def _connections(self, wanted: Collection[str]) -> list[Connection]:
        conns = [c for c in self._reader.connections if c.topic in wanted]
        missing = sorted(set(wanted) - {c.topic for c in conns})
        if missing:
            raise BagError(
                f"bag {self.path} has no topic {missing[0]}; it has {sorted(self.topics)}"
            )
        return conns

    def _indexed(self, topics: Collection[str]) -> Iterator[tuple[Connection, int, bytes, int]]:
        """(connection, bag time ns, raw bytes, index in its topic) of ``topics``, in bag
        order."""
        index: dict[str, int] = {}
        for conn, t, raw in self.raw(self._connections(topics)):
            i = index.get(conn.topic, 0)
            index[conn.topic] = i + 1
            yield conn, t, raw, i

    def decode(self, raw: bytes, cls: Any, msgtype: str, topic: str, index: int) -> Any:
        """Message ``index`` of ``topic``, decoded by rclpy's own deserialiser (rosbags' is
        stricter than the ROS middleware and refuses the trailing alignment bytes
        rmw_fastrtps writes after some messages); BagError naming it if it cannot be, or
        if a sample in it is no measured value (:func:`unmeasured_sample`)."""
        try:
            message = deserialize_message(raw, cls)
        except Exception as exc:  # rclpy raises RMWError and others on bad bytes
            raise BagError(
                f"{self.where(topic, index)}: cannot be decoded as {msgtype}: {one_line(exc)}"
            ) from None
        bad = unmeasured_sample(msgtype, message)
        if bad is not None:
            raise BagError(f"{self.where(topic, index)}: {not_measured(*bad)}")
        return message

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(bag time ns, decoded message) of one topic, in bag order."""
        msgtype = self._connections([topic])[0].msgtype
        try:
            cls = message_class(msgtype)
        except VibTwinError:
            raise BagError(
                f"bag {self.path}: {topic} is {msgtype}, a message type not available in this "
                "ROS 2 installation; it cannot be decoded here"
            ) from None
        for _, t, raw, i in self._indexed([topic]):
            yield t, self.decode(bytes(raw), cls, msgtype, topic, i)

    # ------------------------------------------------------------------ series

    def topic_rows(
        self, topics: Sequence[str], fields: Collection[str] | None = None
    ) -> dict[str, _TopicRows]:
        """Several Imu/JointState topics in one pass over the bag; only ``fields`` (value
        field names, e.g. ``linear_acceleration``; None: all) are kept, with the stamps."""
        decoders: dict[str, _TopicRows] = {}
        for conn, _, raw, _ in self._indexed(topics):
            decoder = decoders.get(conn.topic)
            if decoder is None:
                decoder = decoders[conn.topic] = _TopicRows(self, conn.topic, conn.msgtype, fields)
            decoder.add(bytes(raw))
        return decoders

    def row_blocks(
        self, topics: Sequence[str], fields: Collection[str] | None = None
    ) -> Iterator[tuple[str, dict[str, NDArray[Any]]]]:
        """:meth:`topic_rows` in blocks of at most :data:`CHUNK` messages of one topic, as
        the bag holds them: (topic, {"stamp_ns": (n,), field: (n, width)}), each topic's
        blocks in its order. The memory of a block, not of the record."""
        decoders: dict[str, _TopicRows] = {}
        for conn, _, raw, _ in self._indexed(topics):
            decoder = decoders.get(conn.topic)
            if decoder is None:
                decoder = decoders[conn.topic] = _TopicRows(
                    self, conn.topic, conn.msgtype, fields, CHUNK
                )
            decoder.add(bytes(raw))
            if decoder.count >= CHUNK:
                yield conn.topic, decoder.take()
        for topic, decoder in decoders.items():
            block = decoder.take()
            if block["stamp_ns"].size:
                yield topic, block

    def imus(
        self, topics: Sequence[str], fields: Collection[str] = IMU_FIELDS
    ) -> dict[str, ImuSeries]:
        """Imu topics, read in one pass (vectorised decoding); only ``fields`` of
        ``IMU_FIELDS`` are read, the others are left empty."""
        unknown = sorted(set(fields) - set(IMU_FIELDS))
        if unknown:
            raise BagError(f"Imu fields {unknown} do not exist; the fields are {list(IMU_FIELDS)}")
        decoders = self.topic_rows(topics, fields)
        return {
            topic: ImuSeries(
                _column(decoders.get(topic), "stamp_ns", 0),
                *(_column(decoders.get(topic), f, _IMU_WIDTHS[f]) for f in IMU_FIELDS),
            )
            for topic in topics
        }

    def imu(self, topic: str, fields: Collection[str] = IMU_FIELDS) -> ImuSeries:
        return self.imus([topic], fields)[topic]

    def joint_states(self, topic: str) -> JointStateSeries:
        """Every message of a JointState topic; the joints must stay the same throughout."""
        decoder = self.topic_rows([topic]).get(topic)
        return JointStateSeries(
            _column(decoder, "stamp_ns", 0),
            decoder.names if decoder is not None else (),
            _column(decoder, "position", 0),
            _column(decoder, "velocity", 0),
            _column(decoder, "effort", 0),
        )

    @cached_property
    def config(self) -> dict[str, Any] | None:
        """The run description a twin records on /vib_twin/config, if the bag has it."""
        if not self.topics.get(CONFIG_TOPIC, ("", 0))[1]:
            return None
        for _, m in self.messages(CONFIG_TOPIC):
            try:
                loaded = yaml.load(m.data, Loader=YAML_LOADER)
            except yaml.YAMLError as exc:
                raise BagError(
                    f"{self.where(CONFIG_TOPIC, 0)}: not a YAML run description ({one_line(exc)})"
                ) from None
            return loaded if isinstance(loaded, dict) else None
        return None


# --------------------------------------------------------------------------- decoding

CHUNK = 16_384  # raw messages decoded at once: bounds the raw bytes held in memory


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
        self,
        bag: Bag,
        topic: str,
        msgtype: str,
        fields: Collection[str] | None,
        capacity: int | None = None,  # rows held at once (:meth:`take` empties them)
    ) -> None:
        if msgtype not in (IMU, JOINT_STATE):
            raise BagError(f"bag {bag.path}: {topic} is {msgtype}, not {IMU} or {JOINT_STATE}")
        self.bag, self.topic, self.msgtype = bag, topic, msgtype
        self.cls = message_class(msgtype)
        self.expected = capacity or max(bag.count(topic), 1)
        self.taken = 0  # messages given out by take() before the rows held
        self.fields = fields
        self.layout: CdrLayout | None = None
        self.names: tuple[str, ...] = ()
        self.pending: list[bytes] = []
        self.columns: dict[str, NDArray[Any]] = {}  # stamp_ns (N,), fields (N, width)
        self.count = 0

    def where(self, index: int) -> str:
        return self.bag.where(self.topic, self.taken + index)

    def _decode(self, raw: bytes, index: int) -> Any:
        return self.bag.decode(raw, self.cls, self.msgtype, self.topic, self.taken + index)

    def take(self) -> dict[str, NDArray[Any]]:
        """The rows held (every pending message decoded), given out and emptied."""
        self._flush()
        block = {name: values[: self.count].copy() for name, values in self.columns.items()}
        self.taken += self.count
        self.count = 0
        return block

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
                self._check(name, values[start:stop], start)
        self.count = stop

    def _check(self, name: str, values: NDArray[Any], start: int) -> None:
        """The messages' samples at once, as :meth:`Bag.decode` checks one message's."""
        bad = ~(np.abs(values) <= SAMPLE_LIMITS[name][0])  # NaN compares False
        if not bad.any():
            return
        row, col = (int(i[0]) for i in np.nonzero(bad))
        if self.msgtype == IMU:
            component = ("xyzw" if name == "orientation" else "xyz")[col]
        else:
            component = self.names[col] if col < len(self.names) else str(col)
        field = f"{name}.{component}"
        value = float(values[row, col])
        raise BagError(f"{self.where(start + row)}: {not_measured(name, field, value)}")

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
    values = None if decoder is None else decoder.column(name)
    if values is not None:
        return values
    if name == "stamp_ns":
        return np.zeros(0, dtype=np.int64)
    n = 0 if decoder is None else decoder.count
    not_read = decoder is not None and decoder.fields is not None and name not in decoder.fields
    return np.zeros((0, width) if n == 0 or not_read else (n, 0))
