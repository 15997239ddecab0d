"""Runs too big for the machine and splits too small to be of use (issue 15).

A run held whole in memory (the cab, the table, the joint's free and forced runs) that
needs more than the machine has is refused before it allocates, in one line saying what it
needs, what there is and the longest run that fits; a streamed run (the yaw test) whose bag
cannot fit the output's free space likewise, before the bag exists. The durations are
computed here from /proc/meminfo and the output directory's statvfs, so the run is too big
whatever the machine. The estimate itself is checked against what a short run really holds
(tracemalloc's peak, over two durations: the part that grows with the run).

A split shorter than a second (a file per sample otherwise) or smaller than one MCAP chunk
(1 MiB) is refused by ``vib-twin simulate`` and ``bag_recorder`` alike, naming the minimum.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tracemalloc
from pathlib import Path
from typing import Any

import pytest
from conftest import exe, vib_twin

from vib_twin.bag.errors import BagError
from vib_twin.bag.run_writer import write_run
from vib_twin.bag.writer import MIN_SPLIT_BYTES, split_duration_ns, split_size
from vib_twin.errors import ConfigError
from vib_twin.resources import HeldRun, available_memory, check_fits
from vib_twin.runs import Run
from vib_twin.systems import get_system, load_values
from vib_twin.systems.base import RUN_S

MAX_RATE_HZ = 1e5  # rate_hz's upper bound (the cab's and the table's schema)
UNIT = {"bytes": 1, "KiB": 2**10, "MiB": 2**20, "GiB": 2**30, "TiB": 2**40, "PiB": 2**50}
SIZE = r"([\d.]+) (bytes|KiB|MiB|GiB|TiB|PiB|EiB)"


def size_of(number: str, unit: str) -> float:
    return float(number) * UNIT.get(unit, 2**60)


def meminfo_available() -> float:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable:"):
            return float(line.split()[1]) * 1024
    pytest.skip("no MemAvailable in /proc/meminfo")


def too_long_for_memory() -> float:
    """A duration at MAX_RATE_HZ that needs 1000 times the memory available (each sample
    holds its time at least: 8 bytes), or the longest run if that is enough."""
    duration = min(RUN_S, 1000 * meminfo_available() / (8 * MAX_RATE_HZ))
    if 8 * MAX_RATE_HZ * duration <= meminfo_available():
        pytest.skip("this machine holds even the longest run's times")
    return duration


MEMORY_LINE = re.compile(
    rf"vib-twin: error: duration (\S+) s of (\S+) at rate_hz = 100000 Hz needs about {SIZE} of "
    rf"memory( per point, {SIZE} for 2 points at once)? \(the run is simulated whole\); this "
    rf"machine has {SIZE} available: give a shorter duration( or fewer --jobs)? \(at most "
    r"about (\S+) s here\)"
)


@pytest.mark.parametrize(
    "twin",
    [
        ["simulate", "cab_seat", "--scenario", "flat_6kmh"],
        ["simulate", "isolation_table", "--scenario", "lcd_inspection_diagonal"],
        ["sweep", "cab_seat", "--param", "mount_stiffness", "--values", "1e5", "2e5",
         "--jobs", "2"],
    ],
    ids=["cab", "table", "sweep"],
)  # fmt: skip
def test_a_run_too_big_for_memory_is_refused_up_front(tmp_path: Path, twin: list[str]) -> None:
    duration = too_long_for_memory()
    out = tmp_path / "never"
    where = ["--out", str(out)] if twin[0] == "simulate" else []
    done = subprocess.run(
        [exe("vib-twin"), *twin, "--set", f"rate_hz={MAX_RATE_HZ:g}", "--set",
         f"duration={duration!r}", *where],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    match = MEMORY_LINE.fullmatch(line)
    assert match, line
    seconds, system, need, need_unit = match.group(1, 2, 3, 4)
    assert float(seconds) == pytest.approx(duration, rel=1e-5) and system == twin[1]
    have = size_of(match.group(8), match.group(9))
    assert size_of(need, need_unit) > 100 * have  # 1000 x, less what a sample is sure to hold
    # the advice: the longest run that fits, the duration scaled by what there is
    at_most = float(match.group(11))
    total = size_of(match.group(6), match.group(7)) if match.group(5) else size_of(need, need_unit)
    assert at_most == pytest.approx(duration * have / total, rel=0.02)
    assert not out.exists() and done.stdout == ""


def test_the_longest_run_advised_fits(tmp_path: Path) -> None:
    system = get_system("cab_seat")
    values = load_values(system, None, {"scenario": "flat_6kmh", "rate_hz": MAX_RATE_HZ})
    values["duration"] = too_long_for_memory()
    with pytest.raises(ConfigError, match=r"at most about (\S+) s here") as refused:
        check_fits("cab_seat", system.held_run(values))
    match = re.search(r"at most about (\S+) s here", str(refused.value))
    assert match
    values["duration"] = 0.5 * float(match.group(1))  # half: other processes use memory too
    check_fits("cab_seat", system.held_run(values))


def _peak(system_name: str, values: dict[str, Any], sweep: str | None, bag: Path) -> int:
    """tracemalloc's peak of one run of ``values`` into ``bag`` (or one sweep point)."""
    system = get_system(system_name)
    types = {s.name: s.msgtype for s in system.topics()}
    shutil.rmtree(bag, ignore_errors=True)
    tracemalloc.start()
    try:
        if sweep is None:
            write_run(bag, system.run(values), types, set(types))
        else:  # the point's value as the twin has it (one for every mount: their first)
            value = values[sweep]
            system.sweep(values, sweep, [float(value[0] if isinstance(value, list) else value)])
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        shutil.rmtree(bag, ignore_errors=True)


@pytest.mark.parametrize(
    ("system_name", "scenario", "sweep"),
    [
        ("cab_seat", "bumps_both_sides_4p4kmh", None),
        ("cab_seat", "broadband_mounts", None),
        ("cab_seat", "flat_6kmh", "mount_stiffness"),
        ("isolation_table", "lcd_inspection_diagonal", None),
        ("isolation_table", "lcd_inspection_diagonal", "isolator_stiffness"),
        ("reflexion_joint", "free_response", None),
        ("reflexion_joint", "forced_fx", None),
    ],
)
def test_the_memory_estimate_is_what_a_run_holds(
    tmp_path: Path, system_name: str, scenario: str, sweep: str | None
) -> None:
    """What a run holds more for each second more is within 10 % below to 60 % above the
    estimate (a refusal may err on the side of caution, a little)."""
    system = get_system(system_name)
    short, long = (2.0, 6.0) if system_name == "reflexion_joint" else (10.0, 30.0)
    runs = {}
    for seconds in (short, long):
        values = load_values(system, None, {"scenario": scenario, "duration": seconds})
        _peak(system_name, dict(values), sweep, tmp_path / "warm")  # compiled kernels, caches
        runs[seconds] = (_peak(system_name, dict(values), sweep, tmp_path / "bag"), values)
    held = system.held_run(runs[long][1], messages=sweep is None)
    assert isinstance(held, HeldRun)
    measured = (runs[long][0] - runs[short][0]) / (long - short)
    estimated = held.bytes_for(1.0)
    assert 0.9 * measured <= estimated <= 1.6 * measured, (measured, estimated)


def test_a_yaw_test_whose_bag_cannot_fit_the_disk_is_refused(tmp_path: Path) -> None:
    """The yaw test streams (any duration runs in one segment's memory): its bound is the
    disk. /clock alone, at 10 kHz, takes more than 0.5 MB a second."""
    fs = os.statvfs(tmp_path)
    free = fs.f_bavail * fs.f_frsize
    duration = min(RUN_S, 1000 * free / 5e5)
    if duration * 5e5 <= free:
        pytest.skip("this filesystem holds even the longest run's clock")
    out = tmp_path / "never"
    done = subprocess.run(
        [exe("vib-twin"), "simulate", "reflexion_joint", "--scenario", "yaw_test",
         "--duration", repr(duration), "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    match = re.fullmatch(
        rf"vib-twin: error: bag {re.escape(str(out))}: (\S+) s of this run would take about "
        rf"{SIZE} on disk \(uncompressed\); the filesystem of {re.escape(str(tmp_path))} has "
        rf"{SIZE} free: give a shorter duration \(at most about (\S+) s here\) or write the "
        "bag elsewhere",
        line,
    )
    assert match, line
    need, have = size_of(*match.group(2, 3)), size_of(*match.group(4, 5))
    assert float(match.group(1)) == pytest.approx(duration, rel=1e-5) and need > 100 * have
    assert float(match.group(6)) == pytest.approx(duration * have / need, rel=0.02)
    assert not out.exists()
    # the advice: a run of half the longest it names passes the check (its first second
    # written here, as the run would start)
    yaw = get_system("reflexion_joint")
    run = yaw.run(load_values(yaw, None, {"scenario": "yaw_test", "duration": 1.0}))
    advised = Run(run.leading, iter([next(run.segments)]), 0.5 * float(match.group(6)))
    types = {s.name: s.msgtype for s in yaw.topics()}
    assert write_run(tmp_path / "advised", advised, types, set(types)) > 10000


@pytest.mark.parametrize("value", ["0.0001", "0.5", "0.999", "inf"])
def test_simulate_refuses_a_split_under_a_second(tmp_path: Path, value: str) -> None:
    out = tmp_path / "never"
    done = subprocess.run(
        [exe("vib-twin"), "simulate", "cab_seat", "--scenario", "flat_6kmh", "--duration", "2",
         "--max-duration", value, "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"vib-twin: error: --max-duration {float(value)!r}: a bag file spans at least 1 s of "
        "bag time (shorter splits make a file per sample); valid: a number of seconds >= 1, "
        "or no --max-duration for one file"
    )
    assert not out.exists()


def test_a_split_of_a_second_is_taken(tmp_path: Path) -> None:
    bag = tmp_path / "split"
    vib_twin("simulate", "cab_seat", "--scenario", "flat_6kmh", "--duration", "2",
             "--max-duration", "1", "--out", str(bag))  # fmt: skip
    assert sorted(p.name for p in bag.glob("*.mcap")) == [f"split_{i}.mcap" for i in range(3)]
    assert split_duration_ns("--max-duration", 1.0) == 1_000_000_000
    assert split_duration_ns("--max-duration", 1e300) == 2**62  # one file, whatever the run
    assert split_size("--max-size", MIN_SPLIT_BYTES) == MIN_SPLIT_BYTES
    with pytest.raises(BagError, match=r"--max-size 1048575: a bag file holds at least 1048576"):
        split_size("--max-size", MIN_SPLIT_BYTES - 1)


@pytest.mark.parametrize(
    ("option", "value", "minimum"),
    [
        ("--max-duration", "0.5", "a bag file spans at least 1 s of bag time"),
        ("--max-duration", "nan", "a bag file spans at least 1 s of bag time"),
        ("--max-size", "1000", "a bag file holds at least 1048576 bytes (1 MiB, one MCAP chunk)"),
    ],
)
def test_the_recorder_refuses_a_split_under_the_minimum(
    tmp_path: Path, option: str, value: str, minimum: str
) -> None:
    out = tmp_path / "never"
    done = subprocess.run(
        [exe("bag_recorder"), "-o", str(out), "--all", option, value],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"error: {option} {value}: {minimum}"), line
    assert line.endswith(f"or no {option} for one file")
    assert not out.exists()


def test_the_cab_node_refuses_a_base_motion_too_big_for_memory(ros_env: dict[str, str]) -> None:
    duration = too_long_for_memory()
    done = subprocess.run(
        [exe("cab_seat_sim"), "--ros-args", "-p", f"duration:={duration!r}", "-p",
         f"rate_hz:={MAX_RATE_HZ!r}"],
        capture_output=True, text=True, env=ros_env, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"error: duration {duration:g} s of cab_seat_sim at rate_hz = 100000 Hz")
    assert "of memory (its base motion is made whole first); this machine has" in line
    assert available_memory() > 0
