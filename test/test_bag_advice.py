"""The bag tools' advice works when followed (issue 15).

Every kind of bad bag a user meets (a missing path, an empty directory, a stray file; an
.mcap that is empty, random bytes, 8 bytes, cut inside its header, its first chunk, its
middle or its summary; metadata.yaml missing, stale or not YAML; a .db3 that is not SQLite,
empty, cut short or left mid-transaction; a file of a split bag that holds nothing; a file
of a bag or a loose file given instead of the bag) goes through ``analyze`` and
``bag info``: one line, exit 2, the same line from both, no words of the MCAP or rosbags
libraries ("File end magic is invalid.", "ord() expected a character"). Where the line
advises ``vib-twin bag reindex X``, the test runs exactly that and checks it then succeeds
(the bag reads, without advice) or says the file holds nothing recoverable without advising
again; a ``*.damaged`` file it names exists. A file with nothing to recover is never
advised a reindex. ``bag_player`` opens bags through the same ``Bag``: the same line, and
the advice followed lets it play. Samples no sensor reports (1e300, NaN) are refused in one
line by every verb that reads them, with no numpy warning, for the cab's Imu topics and the
joint rig's JointState and Wrench topics alike.
"""

from __future__ import annotations

import json
import random
import re
import shutil
import struct
import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import exe, vib_twin
from rclpy.serialization import deserialize_message, serialize_message

from vib_twin.bag.cdr import imu_layout
from vib_twin.bag.reader import Bag
from vib_twin.bag.writer import BagWriter
from vib_twin.ros_interface import message_class

HINT = re.compile(r"`vib-twin bag reindex (\S+)`")
# what the libraries say, which must never reach the user
LIBRARY_WORDS = ("magic is invalid", "ord()", "Truncated record", "Unexpected record",
                 "seems to be empty", "Cannot open database")  # fmt: skip
NOTHING = "holds no complete message"


def run(*argv: str) -> tuple[int, str]:
    result = vib_twin(*argv, check=False)
    return result.returncode, result.stderr


def one_error(argv: list[str]) -> str:
    """The one error line of a refused ``vib-twin ARGV`` (without its prefix)."""
    code, err = run(*argv)
    assert code == 2, err
    assert err.startswith("vib-twin: error: ") and err.count("\n") == 1, err
    for words in LIBRARY_WORDS:
        assert words not in err, err
    return err.strip().removeprefix("vib-twin: error: ")


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("advice")
    bags = {}
    for storage in ("mcap", "sqlite3"):
        bags[storage] = root / storage
        vib_twin("simulate", "cab_seat", "--scenario", "bumps_both_sides_4p4kmh", "--duration",
                 "1.0", "--storage", storage, "--out", str(bags[storage]))  # fmt: skip
    return bags


def analysis(path: Path) -> dict[str, Any]:
    """The analysis, without the bag's name and the mark of a bag rebuilt by reindex."""
    doc = json.loads(vib_twin("analyze", str(path), "--json").stdout)
    doc.pop("cut_short", None)
    doc.pop("bag")
    return dict(doc)


# ----------------------------------------------------------------------- the damages


def _storage(bag: Path) -> Path:
    (file,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    return file


def _bytes(make: Callable[[bytes], bytes]) -> Callable[[Path], Path]:
    def damage(bag: Path) -> Path:
        file = _storage(bag)
        file.write_bytes(make(file.read_bytes()))
        return bag

    return damage


def _noise(n: int) -> bytes:
    return random.Random(n).randbytes(n)


def _missing(bag: Path) -> Path:
    return bag.parent / "nowhere"


def _empty_dir(bag: Path) -> Path:
    for p in bag.iterdir():
        p.unlink()
    return bag


def _stray_file(bag: Path) -> Path:
    stray = bag.parent / "notes.txt"
    stray.write_text("not a bag\n")
    return stray


def _no_metadata(bag: Path) -> Path:
    (bag / "metadata.yaml").unlink()
    return bag


def _no_metadata_and_cut(bag: Path) -> Path:
    _bytes(lambda b: b[: len(b) * 2 // 3])(bag)
    return _no_metadata(bag)


def _edit_metadata(edit: Callable[[dict[str, Any]], None]) -> Callable[[Path], Path]:
    def damage(bag: Path) -> Path:
        path = bag / "metadata.yaml"
        doc = yaml.safe_load(path.read_text())
        edit(doc["rosbag2_bagfile_information"])
        path.write_text(yaml.safe_dump(doc))
        return bag

    return damage


def _miscount(info: dict[str, Any]) -> None:
    for t in info["topics_with_message_count"]:
        if t["topic_metadata"]["name"] == "/seat/imu":
            t["message_count"] = 700


def _invalid_yaml(bag: Path) -> Path:
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [version: 9\n")
    return bag


def _empty_split_file(bag: Path) -> Path:
    """A split bag whose second file holds nothing (a recorder killed as it opened it)."""
    (bag / f"{bag.name}_1.mcap").write_bytes(b"")
    return _edit_metadata(lambda i: i["relative_file_paths"].append(f"{bag.name}_1.mcap"))(bag)


def _file_of_a_bag_cut(bag: Path) -> Path:
    _bytes(lambda b: b[: len(b) * 2 // 3])(bag)
    return _storage(bag)  # the user gives the file, not its bag


def _loose_file(make: Callable[[bytes], bytes]) -> Callable[[Path], Path]:
    """One .mcap file alone in a directory that is no bag (a download)."""

    def damage(bag: Path) -> Path:
        data = _storage(bag).read_bytes()
        shutil.rmtree(bag)
        bag.mkdir()
        (bag / "other.txt").write_text("a user's file\n")
        loose = bag / "run.mcap"
        loose.write_bytes(make(data))
        return loose

    return damage


# a writer stopped mid-transaction: rows inserted (more than SQLite's page cache holds, so
# pages reach the file) and never committed; the process ends without closing the database
_UNFINISHED = """
import os, sqlite3, sys
conn = sqlite3.connect(sys.argv[1])
conn.execute("BEGIN")
for i in range(20000):
    conn.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (2, ?, ?)",
                 (10**10 + i, bytes(300)))
os._exit(0)
"""


def _unfinished_transaction(bag: Path) -> Path:
    subprocess.run([sys.executable, "-c", _UNFINISHED, str(_storage(bag))], check=True)
    assert (bag / "sqlite3.db3-journal").stat().st_size > 0
    return bag


def _cut(fraction: float) -> Callable[[bytes], bytes]:
    return lambda b: b[: int(len(b) * fraction)]


# kind: (storage, damage, what following the line does)
#   refused: no advice to follow; nothing: no reindex advised, the file holds nothing;
#   recovers: the advised reindex recovers it; intact: ... and the analysis is the intact one
KINDS: dict[str, tuple[str, Callable[[Path], Path], str]] = {
    "missing path": ("mcap", _missing, "refused"),
    "empty directory": ("mcap", _empty_dir, "refused"),
    "stray file": ("mcap", _stray_file, "refused"),
    "0-byte .mcap": ("mcap", _bytes(lambda b: b""), "nothing"),
    "random-bytes .mcap": ("mcap", _bytes(lambda b: _noise(5000)), "nothing"),
    "8-byte .mcap (its magic)": ("mcap", _bytes(lambda b: b[:8]), "nothing"),
    "8 random bytes .mcap": ("mcap", _bytes(lambda b: _noise(8)), "nothing"),
    "MCAP magic then noise": ("mcap", _bytes(lambda b: b[:8] + _noise(100)), "nothing"),
    ".mcap cut inside its header": ("mcap", _bytes(lambda b: b[:40]), "nothing"),
    ".mcap cut inside its first chunk": ("mcap", _bytes(lambda b: b[:5000]), "recovers"),
    ".mcap cut in the middle": ("mcap", _bytes(_cut(2 / 3)), "recovers"),
    ".mcap cut inside its summary": ("mcap", _bytes(lambda b: b[:-200]), "intact"),
    "metadata.yaml missing": ("mcap", _no_metadata, "intact"),
    "metadata.yaml missing, file cut": ("mcap", _no_metadata_and_cut, "recovers"),
    "metadata.yaml stale": ("mcap", _edit_metadata(_miscount), "intact"),
    "metadata.yaml not YAML": ("mcap", _invalid_yaml, "intact"),
    "a split file holding nothing": ("mcap", _empty_split_file, "intact"),
    "a file of a bag, cut": ("mcap", _file_of_a_bag_cut, "recovers"),
    "a loose .mcap, cut": ("mcap", _loose_file(_cut(2 / 3)), "recovers"),
    "a loose .mcap of noise": ("mcap", _loose_file(lambda b: _noise(3000)), "nothing"),
    "sqlite3: metadata.yaml missing": ("sqlite3", _no_metadata, "intact"),
    "sqlite3: metadata.yaml stale": ("sqlite3", _edit_metadata(_miscount), "intact"),
    "sqlite3: metadata.yaml not YAML": ("sqlite3", _invalid_yaml, "intact"),
    "a .db3 that is not SQLite": ("sqlite3", _bytes(lambda b: _noise(5000)), "nothing"),
    "an empty .db3": ("sqlite3", _bytes(lambda b: b""), "nothing"),
    "a sqlite3 bag cut short": ("sqlite3", _bytes(_cut(1 / 2)), "nothing"),
    "a sqlite3 bag left mid-transaction": ("sqlite3", _unfinished_transaction, "intact"),
}


def _contents(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in directory.iterdir() if p.is_file()}


@pytest.mark.parametrize("kind", list(KINDS))
def test_the_advice_for_a_bad_bag_works_when_followed(
    kind: str, sources: dict[str, Path], tmp_path: Path
) -> None:
    storage, damage, outcome = KINDS[kind]
    bag = tmp_path / sources[storage].name
    shutil.copytree(sources[storage], bag)
    path = damage(bag)
    line = one_error(["analyze", str(path)])
    assert one_error(["bag", "info", str(path)]) == line  # the same checks, the same words
    assert line.startswith(f"bag {path}"), line
    hint = HINT.search(line)
    if outcome in ("refused", "nothing"):
        assert hint is None and "bag reindex" not in line, line
        if outcome == "nothing":
            assert NOTHING in line and "copy it again" in line, line
        return
    assert hint is not None, line
    before = _contents(bag)
    code, err = run("bag", "reindex", hint.group(1))  # the advice, to the letter
    assert code == 0, err
    assert "vib-twin: error" not in err and "Traceback" not in err, err
    for name in re.findall(r"(\S+\.damaged)", err):
        assert before[name.removesuffix(".damaged")] == (bag / name).read_bytes(), err
    code, err = run("bag", "info", str(path))
    assert code == 0, err
    code, err = run("analyze", str(path))
    assert HINT.search(err) is None and "Traceback" not in err, err  # never advised again
    if outcome == "intact":  # every message committed was whole: the intact bag's analysis
        assert analysis(path) == analysis(sources[storage])
    if kind == "a loose .mcap, cut":  # recovered in place: no metadata.yaml beside it
        assert not (bag / "metadata.yaml").exists()
        assert (bag / "other.txt").read_text() == "a user's file\n"


@pytest.mark.parametrize(
    "make",
    [lambda b: b"", lambda b: _noise(5000), lambda b: b[:8], lambda b: b[:40]],
    ids=["0 bytes", "random bytes", "8 bytes", "cut inside its header"],
)
def test_reindex_of_a_file_that_holds_nothing_changes_nothing_and_advises_nothing(
    make: Callable[[bytes], bytes], sources: dict[str, Path], tmp_path: Path
) -> None:
    bag = tmp_path / "b"
    shutil.copytree(sources["mcap"], bag)
    _bytes(make)(bag)
    before = _contents(bag)
    line = one_error(["bag", "reindex", str(bag)])
    assert line.startswith(f"bag {bag}: nothing to recover: mcap.mcap {NOTHING} ("), line
    assert line.endswith("; nothing was changed") and HINT.search(line) is None, line
    assert ".damaged" not in line and _contents(bag) == before


def test_a_split_file_holding_nothing_is_set_aside_and_the_others_kept(
    sources: dict[str, Path], tmp_path: Path
) -> None:
    bag = tmp_path / "mcap"
    shutil.copytree(sources["mcap"], bag)
    _empty_split_file(bag)
    line = one_error(["analyze", str(bag)])
    assert line == (
        f"bag {bag}: mcap_1.mcap {NOTHING} (it is empty: 0 bytes); `vib-twin bag reindex "
        f"{bag}` sets it aside as mcap_1.mcap.damaged and lists the other files"
    )
    code, err = run("bag", "reindex", str(bag))
    assert code == 0, err
    assert "mcap_1.mcap: holds no complete message (it is empty: 0 bytes); set aside as " \
        "mcap_1.mcap.damaged, not listed" in err  # fmt: skip
    assert (bag / "mcap_1.mcap.damaged").read_bytes() == b""
    assert not (bag / "mcap_1.mcap").exists()
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["mcap.mcap"]
    assert (
        "mcap_1.mcap set aside as mcap_1.mcap.damaged" in info["custom_data"]["vib_twin.cut_short"]
    )


def test_a_sqlite3_bag_s_metadata_is_rebuilt_as_its_writer_wrote_it(
    sources: dict[str, Path], tmp_path: Path
) -> None:
    bag = tmp_path / "sqlite3"
    shutil.copytree(sources["sqlite3"], bag)
    (bag / "metadata.yaml").unlink()
    code, err = run("bag", "reindex", str(bag))
    assert code == 0 and err == "sqlite3.db3: intact, 5006 messages\n", err
    new = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    old = yaml.safe_load((sources["sqlite3"] / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    assert new == old


# ----------------------------------------------------------------------- the real command


def real(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [exe("vib-twin"), *argv], capture_output=True, text=True, timeout=120, check=False
    )


def test_the_issue_s_cases_through_the_real_command(
    sources: dict[str, Path], tmp_path: Path
) -> None:
    """Reindex of a 0-byte and of a random-bytes .mcap names no .damaged file and writes
    none; bag info of a stray .mcap advises a reindex only where one recovers it, and that
    one then works; an 8-byte file's line is in the tools' own words."""
    data = _storage(sources["mcap"]).read_bytes()
    for name, content in (("zero", b""), ("noise", _noise(5000))):
        bag = tmp_path / name
        shutil.copytree(sources["mcap"], bag)
        (bag / "mcap.mcap").write_bytes(content)
        result = real("bag", "reindex", str(bag))
        assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
        assert f"mcap.mcap {NOTHING}" in result.stderr and ".damaged" not in result.stderr
        assert sorted(p.name for p in bag.iterdir()) == ["mcap.mcap", "metadata.yaml"]
    stray = tmp_path / "stray.mcap"
    stray.write_bytes(data[: len(data) // 2])
    info = real("bag", "info", str(stray))
    assert info.returncode == 2 and info.stderr.count("\n") == 1, info.stderr
    hint = HINT.search(info.stderr)
    assert hint is not None and hint.group(1) == str(stray), info.stderr
    followed = real("bag", "reindex", hint.group(1))
    assert followed.returncode == 0, followed.stderr
    assert followed.stdout.startswith(f"wrote {stray} (")
    assert real("bag", "info", str(stray)).returncode == 0
    eight = tmp_path / "eight"
    eight.mkdir()
    (eight / "eight.mcap").write_bytes(data[:8])
    result = real("analyze", str(eight / "eight.mcap"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "ord()" not in result.stderr and "bag reindex" not in result.stderr
    assert f"eight.mcap {NOTHING} (it ends right after its MCAP magic (8 bytes)" in result.stderr


# ----------------------------------------------------------------------- samples past a sensor


def _rewrite(source: Path, target: Path, topic: str, edit: Callable[[bytes, str], bytes]) -> Path:
    """``source``'s messages, those of ``topic`` from its 500th on edited, with the
    project's writer."""
    with Bag(source) as bag:
        messages = [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in bag.raw()]
    seen = 0
    with BagWriter(target) as writer:
        for name, msgtype, ns, data in messages:
            writer.add_topic(name, msgtype)
            if name == topic:
                data = edit(data, msgtype) if seen >= 500 else data
                seen += 1
            writer.write(name, ns, data)
    return target


def _huge_z(data: bytes, msgtype: str) -> bytes:
    offset = imu_layout("seat_link").dtype.fields["linear_acceleration"][1] + 16
    return data[:offset] + struct.pack("<d", 1e300) + data[offset + 8 :]


def test_huge_samples_give_one_line_and_no_numpy_warning(
    sources: dict[str, Path], tmp_path: Path
) -> None:
    bag = _rewrite(sources["mcap"], tmp_path / "huge", "/seat/imu", _huge_z)
    line = (
        f"vib-twin: error: bag {bag}: /seat/imu message 500 (huge.mcap): linear_acceleration.z "
        "is 1e+300, not a measured value (valid: finite, within ±1e+06 m/s^2, about 100,000 "
        "g: beyond any accelerometer's range)\n"
    )
    compare = ["compare", str(sources["mcap"]), str(bag), "--out", str(tmp_path / "c")]
    for argv in (["analyze", str(bag)], ["report", str(bag), "--out", str(tmp_path / "r")],
                 compare):  # fmt: skip
        result = real(*argv)
        assert (result.returncode, result.stderr) == (2, line), (argv, result.stderr)
    assert not list(tmp_path.glob("[rc]/*"))  # nothing written


@pytest.fixture(scope="module")
def joint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("joint") / "joint"
    vib_twin("simulate", "reflexion_joint", "--scenario", "yaw_test", "--duration", "2.5",
             "--out", str(out))  # fmt: skip
    return out


def _first_value(path: str, value: float) -> Callable[[bytes, str], bytes]:
    def edit(data: bytes, msgtype: str) -> bytes:
        message = deserialize_message(data, message_class(msgtype))
        if path == "wrench.force.x":
            message.wrench.force.x = value
        else:
            values = list(getattr(message, path))
            values[0] = value
            setattr(message, path, values)
        return bytes(serialize_message(message))

    return edit


@pytest.mark.parametrize(
    ("topic", "field", "valid"),
    [
        ("/rig/joint_states", "position", "±1e+09 m or rad"),
        ("/rig/joint_states", "velocity", "±1e+06 m/s or rad/s"),
        ("/rig/constraint_efforts", "effort", "±1e+09 N or N*m"),
        ("/rig/actuator_wrench", "wrench.force.x", "±1e+09 N"),
    ],
)
def test_the_joint_rig_s_samples_are_checked_alike(
    joint: Path, tmp_path: Path, topic: str, field: str, valid: str
) -> None:
    bag = _rewrite(joint, tmp_path / "huge", topic, _first_value(field, 1e300))
    if field.startswith("wrench"):
        shown = field
    else:
        with Bag(joint) as opened:
            shown = f"{field}.{opened.joint_states(topic).names[0]}"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow warning would end the run otherwise
        line = one_error(["analyze", str(bag)])
        assert one_error(["report", str(bag), "--out", str(tmp_path / "r")]) == line
    assert line == (
        f"bag {bag}: {topic} message 500 (huge.mcap): {shown} is 1e+300, not a measured value "
        f"(valid: finite, within {valid})"
    )
    assert not list(tmp_path.glob("r/*"))  # nothing written


# ----------------------------------------------------------------------- bag_player


@pytest.mark.parametrize(
    "kind",
    [".mcap cut in the middle", "a sqlite3 bag left mid-transaction", "0-byte .mcap"],
)
def test_bag_player_refuses_as_analyze_and_plays_once_the_advice_is_followed(
    kind: str,
    sources: dict[str, Path],
    tmp_path: Path,
    ros_env: dict[str, str],
) -> None:
    storage, damage, outcome = KINDS[kind]
    bag = tmp_path / storage
    shutil.copytree(sources[storage], bag)
    damage(bag)
    line = one_error(["analyze", str(bag)])

    def play() -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [exe("bag_player"), str(bag), "--discovery-settle", "0", "--rate", "4"],
            env=ros_env, capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip

    refused = play()
    assert refused.returncode == 2, refused.stderr
    assert refused.stderr.splitlines() == [f"error: {line}"]
    if outcome == "nothing":  # no advice to follow: the file holds nothing
        assert HINT.search(line) is None and "nothing in it can be recovered" in line, line
        return
    hint = HINT.search(line)
    assert hint is not None and hint.group(1) == str(bag), line
    assert run("bag", "reindex", hint.group(1))[0] == 0
    played = play()
    assert played.returncode == 0, played.stderr
    assert re.search(r"done: \d+ messages", played.stderr), played.stderr
