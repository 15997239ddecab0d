"""MCAP chunk CRCs: every writer writes them, every reader checks them, reindex keeps the rest.

The chunks are read here with the ``mcap`` package (its own CRC check), not with vib_twin's
code. A byte flipped inside a chunk's records, where the chunk still decompresses (always
for an uncompressed chunk, for a zstd one at a byte the frame does not check), is caught
by ``analyze``, ``export``, ``bag info`` (``--check``: every chunk) and ``bag_player`` as
one line naming the file and the chunk's offset, exit 2; ``bag reindex`` leaves that chunk
out and keeps every message of the others. A chunk with CRC 0 ("not computed") reads
unchecked, as vib_twin's bags did before it wrote CRCs.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
import zlib
from collections import defaultdict
from pathlib import Path

import pytest
from conftest import exe, vib_twin
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from vib_twin.analysis import cab_seat
from vib_twin.bag.reader import Bag
from vib_twin.bag.writer import BagWriter

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

SCENARIO = "bumps_both_sides_4p4kmh"
Raw = dict[str, list[tuple[int, bytes]]]  # topic -> (log time, bytes) in file order


class StoredChunk:
    """One chunk record of a file: where it is and where its stored records are."""

    def __init__(self, data: bytes, offset: int) -> None:
        self.offset = offset
        start, end, self.size, self.crc = struct.unpack_from("<QQQI", data, offset + 9)
        (name_size,) = struct.unpack_from("<I", data, offset + 9 + 28)
        at = offset + 9 + 32
        self.compression = data[at : at + name_size].decode()
        (stored_size,) = struct.unpack_from("<Q", data, at + name_size)
        self.records_start = at + name_size + 8
        self.records_end = self.records_start + stored_size
        self.record = Chunk(
            compression=self.compression,
            data=data[self.records_start : self.records_end],
            message_start_time=start,
            message_end_time=end,
            uncompressed_crc=self.crc,
            uncompressed_size=self.size,
        )

    def messages(self, topics: dict[int, str]) -> Raw:
        """Its messages, read by ``mcap`` (which checks the CRC where it is not 0)."""
        out: Raw = defaultdict(list)
        for record in breakup_chunk(self.record, validate_crc=True):
            if isinstance(record, Message):
                out[topics[record.channel_id]].append((record.log_time, bytes(record.data)))
        return out


def chunks(file: Path) -> tuple[list[StoredChunk], dict[int, str]]:
    """The file's chunks in file order and its channels' topics, from its summary."""
    data = file.read_bytes()
    with file.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    offsets = sorted(c.chunk_start_offset for c in summary.chunk_indexes)
    topics = {cid: c.topic for cid, c in summary.channels.items()}
    return [StoredChunk(data, o) for o in offsets], topics


def raw(file: Path) -> Raw:
    out: Raw = defaultdict(list)
    with file.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, bytes(message.data)))
    return out


def patched(file: Path, at: int, value: bytes) -> None:
    data = bytearray(file.read_bytes())
    data[at : at + len(value)] = value
    file.write_bytes(bytes(data))


def refused(argv: list[str], *fragments: str) -> str:
    result = vib_twin(*argv, check=False)
    err = result.stderr
    assert result.returncode == 2, err
    assert err.startswith("vib-twin: error: ") and err.count("\n") == 1, err
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"
    return err


def crc_line(bag: Path, file: Path, chunk: StoredChunk) -> str:
    return (
        f"bag {bag}: {file.name}: chunk at offset {chunk.offset} fails its CRC "
        f"(stored 0x{chunk.crc:08x}, computed 0x"
    )


@pytest.fixture(scope="module")
def bulk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The cab's bump run written by the batch path (McapBulkWriter), uncompressed."""
    bag = tmp_path_factory.mktemp("crc") / "bulk"
    vib_twin("simulate", "cab_seat", "--scenario", SCENARIO, "--duration", "2.0",
             "--out", str(bag))  # fmt: skip
    return bag


@pytest.fixture(scope="module")
def per_message(bulk: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[bool, Path]:
    """The same messages written by BagWriter (the recorder's writer): plain and zstd."""
    (file,) = bulk.glob("*.mcap")
    with file.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages = [
            (channel.topic, message.log_time, bytes(message.data))
            for _, channel, message in make_reader(f).iter_messages()
        ]
    bags = {}
    for compress in (False, True):
        bag = tmp_path_factory.mktemp("crc") / ("zstd" if compress else "plain")
        with BagWriter(bag, compress=compress) as writer:
            for topic, ns, data in messages:
                writer.add_topic(topic, types[topic])
                writer.write(topic, ns, data)
        bags[compress] = bag
    return bags


def test_every_writer_writes_each_chunk_s_crc(bulk: Path, per_message: dict[bool, Path]) -> None:
    for bag in (bulk, *per_message.values()):
        (file,) = bag.glob("*.mcap")
        found, topics = chunks(file)
        assert len(found) >= 3, bag
        for chunk in found:
            records = zstd.decompress(chunk.record.data) if chunk.compression else chunk.record.data
            assert chunk.crc == zlib.crc32(records) != 0, (bag, chunk.offset)
            chunk.messages(topics)  # mcap's own check agrees
        assert {c.compression for c in found} == {"zstd" if bag == per_message[True] else ""}
    assert vib_twin("bag", "info", str(bulk), "--check").stdout.count("every CRC matches") == 1


def test_a_byte_flipped_in_a_chunk_is_named_by_file_and_offset_and_reindex_keeps_the_rest(
    bulk: Path, tmp_path: Path
) -> None:
    bag = tmp_path / "flipped"
    shutil.copytree(bulk, bag)
    (file,) = bag.glob("*.mcap")
    before = raw(file)
    found, topics = chunks(file)
    bad = found[1]
    lost = bad.messages(topics)
    assert sum(map(len, lost.values())) > 100
    # the last byte of the chunk's last message: a float's, the records still parse
    at = bad.records_end - 1
    patched(file, at, bytes([file.read_bytes()[at] ^ 0x01]))
    line = crc_line(bag, file, bad)
    hint = f"`vib-twin bag reindex {bag}` keeps every other chunk"
    for argv in (["analyze", str(bag)], ["bag", "info", str(bag), "--check"],
                 ["bag", "info", str(bag)], ["report", str(bag), "--out", str(tmp_path / "r")],
                 ["compare", str(bulk), str(bag), "--out", str(tmp_path / "c")],
                 ["export", str(bag), "--out", str(tmp_path / "x")]):  # fmt: skip
        refused(argv, line, hint)
    assert not (tmp_path / "x").exists()

    result = vib_twin("bag", "reindex", str(bag))
    assert f"chunk at offset {bad.offset} fails its CRC" in result.stderr, result.stderr
    assert (bag / f"{file.name}.damaged").exists()
    after = raw(file)
    for topic, items in before.items():
        gone = set(lost.get(topic, []))
        assert after[topic] == [m for m in items if m not in gone], topic
    assert sum(map(len, after.values())) == sum(map(len, before.values())) - sum(
        map(len, lost.values())
    )
    info = vib_twin("bag", "info", str(bag), "--check").stdout
    assert "every CRC matches" in info


def test_a_zstd_chunk_that_still_decompresses_fails_its_crc(
    per_message: dict[bool, Path], tmp_path: Path
) -> None:
    bag = tmp_path / "zstd"
    shutil.copytree(per_message[True], bag)
    (file,) = bag.glob("*.mcap")
    before = raw(file)
    found, topics = chunks(file)
    bad = found[1]
    lost = bad.messages(topics)
    stored = bytearray(bad.record.data)
    # a byte of the frame's compressed content whose flip still decompresses, to the size
    for at in range(len(stored) // 2, len(stored)):
        stored[at] ^= 0x01
        try:
            records = zstd.decompress(bytes(stored))
        except zstd.ZstdError:
            records = b""
        if len(records) == bad.size and zlib.crc32(records) != bad.crc:
            break
        stored[at] ^= 0x01
    else:
        pytest.fail("no byte of the zstd chunk decompresses when flipped")
    patched(file, bad.records_start, bytes(stored))
    line = crc_line(bag, file, bad)
    for argv in (["analyze", str(bag)], ["bag", "info", str(bag), "--check"]):
        refused(argv, line)
    vib_twin("bag", "reindex", str(bag))
    after = raw(file)
    for topic, items in before.items():
        gone = set(lost.get(topic, []))
        assert after[topic] == [m for m in items if m not in gone], topic


def test_chunks_without_crc_read_unchecked_as_before(bulk: Path, tmp_path: Path) -> None:
    bag = tmp_path / "no_crc"
    shutil.copytree(bulk, bag)
    (file,) = bag.glob("*.mcap")
    found, _ = chunks(file)
    for chunk in found:
        patched(file, chunk.offset + 9 + 24, bytes(4))  # uncompressed_crc = 0
    assert {c.crc for c in chunks(file)[0]} == {0}
    with Bag(bulk) as intact, Bag(bag) as unchecked:
        want, got = cab_seat.analyze_bag(intact), cab_seat.analyze_bag(unchecked)
    want.pop("bag"), got.pop("bag")
    assert got == want
    info = vib_twin("bag", "info", str(bag), "--check").stdout
    assert f"{len(found)} chunks read: none has a CRC (not computed)" in info, info


def test_bag_player_refuses_a_chunk_that_fails_its_crc(
    bulk: Path, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    bag = tmp_path / "flipped"
    shutil.copytree(bulk, bag)
    (file,) = bag.glob("*.mcap")
    bad = chunks(file)[0][2]
    at = bad.records_end - 1
    patched(file, at, bytes([file.read_bytes()[at] ^ 0x01]))
    result = subprocess.run(
        [exe("bag_player"), str(bag), "--discovery-settle", "0"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert crc_line(bag, file, bad) in lines[0], lines[0]
