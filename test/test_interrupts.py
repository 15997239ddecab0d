"""SIGINT and SIGTERM of every kind of command (issue 15): one line, exit 130 / 143, no
traceback, and nothing left half-written without saying so.

The real ``vib-twin`` process is stopped while it works: ``simulate`` into split MCAP,
sqlite3 and zstd bags (the bag closed with what was written: every file it lists reads in
rosbags, with the counts it says), ``sweep`` on a process pool (no worker left running),
``export`` (nothing written) and ``bag reindex`` (the bag as it was). Each waits for a sign
of the work under way on disk or in /proc (polled), never a fixed sleep. A signal in the
middle of a file switch and at the very end of a bag is sent by the writer itself, in
process, at the instant asked for. A console script stopped while it still imports (a
node takes a second) says so in one line.
"""

from __future__ import annotations

import ast
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import ROOT, exe, vib_twin
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vib_twin.bag import metadata
from vib_twin.bag.encode import encode_bytes
from vib_twin.bag.metadata import CUT_SHORT
from vib_twin.bag.run_writer import write_run
from vib_twin.ros_interface import ClockColumns
from vib_twin.runs import Run, Segment, TopicBatch
from vib_twin.stopping import PROGRAMS, Stopped

WHY = {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)"}
DEADLINE_S = 120  # for the work to show on disk: a sign of a broken test, not a timing


def bag_info(bag: Path) -> dict[str, Any]:
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert isinstance(doc, dict)
    return doc


def assert_bag_true(bag: Path) -> dict[str, int]:
    """metadata.yaml lists exactly the storage files there are, rosbags reads every one of
    them and counts what it says, per topic; the counts."""
    doc = bag_info(bag)
    present = sorted(p.name for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))
    assert sorted(doc["relative_file_paths"]) == present
    said = {
        t["topic_metadata"]["name"]: t["message_count"] for t in doc["topics_with_message_count"]
    }
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        read = dict(Counter(c.topic for c, _, _ in reader.messages()))
    assert {t: n for t, n in said.items() if n} == read
    assert (
        sum(f["message_count"] for f in doc["files"]) == doc["message_count"] == sum(read.values())
    )
    return read


def wait_for(what: Callable[[], bool], proc: subprocess.Popen[str]) -> None:
    """Poll until ``what`` holds, while ``proc`` runs."""
    deadline = time.monotonic() + DEADLINE_S
    while not what():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the work never showed"
        time.sleep(0.02)


def one_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    (line,) = stderr.strip().splitlines()
    return line


def test_programs_are_the_console_scripts() -> None:
    """stopping.PROGRAMS (the scripts stopped in one line while they start) is setup.py's."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    nodes = next(
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES"
    )
    assert isinstance(nodes, ast.Dict)
    names = {k.value for k in nodes.keys if isinstance(k, ast.Constant)}
    assert PROGRAMS == names | {"vib-twin"}


@pytest.mark.parametrize(
    ("storage", "sig", "wait_for_file"),
    [
        # every storage, both signals, in the first file and in later ones
        (["--max-duration", "1"], signal.SIGTERM, 2),
        (["--storage", "sqlite3", "--max-duration", "1"], signal.SIGINT, 0),
        (["--compress", "--max-duration", "1"], signal.SIGINT, 1),
    ],
    ids=["mcap-term", "sqlite3-int", "zstd-int"],
)
def test_a_signal_during_simulate_leaves_a_closed_true_bag(
    tmp_path: Path, storage: list[str], sig: signal.Signals, wait_for_file: int
) -> None:
    bag = tmp_path / "stopped"
    run = subprocess.Popen(
        [exe("vib-twin"), "simulate", "reflexion_joint", "--scenario", "yaw_test",
         "--duration", "120", *storage, "--out", str(bag)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        wait_for(lambda: any(bag.glob(f"stopped_{wait_for_file}.*")), run)
        run.send_signal(sig)
        _, stderr = run.communicate(timeout=60)
    finally:
        run.kill()
    assert run.returncode == 128 + sig, stderr
    line = one_line(stderr)
    what = WHY[sig].split()[0]
    assert line.startswith(f"vib-twin: {what}: bag {bag}: cut short ({WHY[sig]})"), line
    counts = assert_bag_true(bag)
    assert f"it holds the {sum(counts.values())} messages written" in line
    assert bag_info(bag)["custom_data"] == {CUT_SHORT: WHY[sig]}
    assert len(bag_info(bag)["relative_file_paths"]) >= wait_for_file + 1


def _clock_run(seconds: int) -> Run:
    """/clock at 1 kHz, a segment of 1 s at a time."""

    def segments() -> Iterator[Segment]:
        for s in range(seconds):
            stamps = (np.arange(1000, dtype=np.int64) + 1000 * s) * 1_000_000
            batch = TopicBatch("/clock", stamps, encode_bytes(ClockColumns(stamps)))
            yield Segment((batch,), 1000)

    return Run((), segments())


CLOCK = {"/clock": "rosgraph_msgs/msg/Clock"}


@pytest.mark.parametrize("switch", [1, 2])
def test_a_signal_during_a_file_switch_waits_for_the_switch(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, switch: int
) -> None:
    """SIGINT sent from inside metadata.yaml's rewrite at a split (the writer is between
    two files): the switch completes, then the bag is closed, every file listed and true."""
    writes = {"n": 0}
    real_write = metadata.write

    def write_and_signal(*args: Any, **kwargs: Any) -> Path:
        writes["n"] += 1
        if writes["n"] == switch:
            os.kill(os.getpid(), signal.SIGINT)  # handled once this write's section ends
        return real_write(*args, **kwargs)

    monkeypatch.setattr(metadata, "write", write_and_signal)
    bag = tmp_path / "switch"
    with pytest.raises(Stopped) as stopped:
        write_run(bag, _clock_run(10), CLOCK, CLOCK, max_duration_ns=1_000_000_000)
    assert stopped.value.status == 130
    (note,) = stopped.value.__notes__
    assert note.startswith(f"bag {bag}: cut short (interrupted (SIGINT))"), note
    # the switch completed and the write under way went into the new file; then it stopped
    assert assert_bag_true(bag) == {"/clock": 1000 * (switch + 1)}
    names = bag_info(bag)["relative_file_paths"]
    assert names == [f"switch_{i}.mcap" for i in range(switch + 1)]


def test_a_signal_as_a_whole_bag_closes_leaves_it_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A signal while the last file and metadata.yaml are written: the bag is whole, not
    marked cut short, and the stop comes after it."""
    real_write = metadata.write

    def write_and_signal(*args: Any, **kwargs: Any) -> Path:
        os.kill(os.getpid(), signal.SIGTERM)
        return real_write(*args, **kwargs)

    monkeypatch.setattr(metadata, "write", write_and_signal)
    bag = tmp_path / "whole"
    with pytest.raises(Stopped) as stopped:
        write_run(bag, _clock_run(3), CLOCK, CLOCK)
    assert stopped.value.status == 143
    assert assert_bag_true(bag) == {"/clock": 3000}
    assert bag_info(bag)["custom_data"] is None


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _session(pid: int) -> list[int]:
    """Processes still in the session of ``pid`` (its workers), zombies left out."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_sweep_and_its_workers(sig: signal.Signals) -> None:
    """Ctrl-C reaches every process of the command (here: the whole session); SIGTERM the
    main one only. Either way one line, and no worker runs on."""
    sweep = subprocess.Popen(
        [exe("vib-twin"), "sweep", "cab_seat", "--param", "mount_stiffness", "--values",
         *(str(k * 1e5) for k in range(1, 9)), "--jobs", "2", "--set", "duration=600"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        wait_for(lambda: len(_children(sweep.pid)) >= 2, sweep)
        if sig == signal.SIGINT:
            os.killpg(sweep.pid, sig)
        else:
            sweep.send_signal(sig)
        _, stderr = sweep.communicate(timeout=60)
        deadline = time.monotonic() + 10
        while _session(sweep.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _session(sweep.pid) == []
    finally:
        for pid in _session(sweep.pid):
            os.kill(pid, signal.SIGKILL)
        sweep.kill()
    assert sweep.returncode == 128 + sig, stderr
    what, _, name = WHY[sig].partition(" ")
    assert one_line(stderr) == f"vib-twin: {what}: stopped {name}"


@pytest.fixture(scope="module")
def yaw_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("yaw") / "yaw"
    vib_twin("simulate", "reflexion_joint", "--scenario", "yaw_test", "--duration", "6",
             "--max-duration", "2", "--out", str(bag))  # fmt: skip
    return bag


def test_a_signal_during_export_writes_nothing(yaw_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "tables"
    export = subprocess.Popen(
        [exe("vib-twin"), "export", str(yaw_bag), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:  # its staging directory: the tables are being written
        wait_for(lambda: out.exists() and any(out.glob(".vib_twin_writing_*")), export)
        export.send_signal(signal.SIGINT)
        _, stderr = export.communicate(timeout=60)
    finally:
        export.kill()
    assert export.returncode == 130, stderr
    line = one_line(stderr)
    assert (
        line == f"vib-twin: interrupted: --out {out}: nothing was written ({out} is removed again)"
    )
    assert not out.exists()


def _digests(bag: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(bag.iterdir())}


@pytest.mark.parametrize("sig", [signal.SIGTERM])  # SIGINT goes the same way (simulate's)
def test_a_signal_during_reindex_leaves_the_bag_as_it_was(
    yaw_bag: Path, tmp_path: Path, sig: signal.Signals
) -> None:
    """A bag of files cut short (no metadata.yaml, every file's end gone): reindex
    stopped while it rewrites the second file puts every file back as it was."""
    bag = tmp_path / "cut"
    shutil.copytree(yaw_bag, bag)
    (bag / "metadata.yaml").unlink()
    for path in bag.glob("*.mcap"):
        with path.open("r+b") as f:
            f.truncate(path.stat().st_size - 1000)
    before = _digests(bag)
    reindex = subprocess.Popen(
        [exe("vib-twin"), "bag", "reindex", str(bag)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:  # the second file set aside: the first one is rewritten already
        wait_for(lambda: (bag / "yaw_1.mcap.damaged").exists(), reindex)
        reindex.send_signal(sig)
        _, stderr = reindex.communicate(timeout=60)
    finally:
        reindex.kill()
    assert reindex.returncode == 128 + sig, stderr
    line = one_line(stderr)
    what = WHY[sig].split()[0]
    assert line == (
        f"vib-twin: {what}: bag {bag}: reindex stopped before it finished; the bag is as it was"
    )
    assert _digests(bag) == before
    vib_twin("bag", "reindex", str(bag))  # and it still reindexes
    assert_bag_true(bag)


@pytest.mark.parametrize("program", ["cab_seat_sim", "vib-twin"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_console_script_stopped_while_it_starts_says_so_in_one_line(
    program: str, sig: signal.Signals
) -> None:
    """The signal comes as the package is imported (sent by the process itself, right
    after ``import vib_twin``, as a Ctrl-C during a node's second of imports would)."""
    code = (
        f"import sys; sys.argv[0] = {program!r}; import os, signal, time, vib_twin; "
        f"os.kill(os.getpid(), {int(sig)}); time.sleep(30)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 128 + sig
    assert one_line(done.stderr) == f"{program}: {WHY[sig]} while starting; nothing was done"
    # any other program importing vib_twin keeps Python's own handling
    other = code.replace(repr(program), "'python'")
    done = subprocess.run([sys.executable, "-c", other], capture_output=True, text=True, timeout=60)
    if sig == signal.SIGINT:
        assert "KeyboardInterrupt" in done.stderr
    else:
        assert done.returncode == -sig and done.stderr == ""
