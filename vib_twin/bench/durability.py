"""``vib-twin bench --durability [--hours H] [--split S] [--bag DIR] [--json FILE]``.

Issue 7's long run: the yaw durability test (rig + PD in lockstep, 10 kHz control, 10 RK4
substeps) simulated for H hours (default 1) and streamed into a bag split every S s of bag
time (default 60) with zstd chunks, as ``vib-twin simulate reflexion_joint --scenario
yaw_test --duration 3600 --max-duration 60 --compress`` writes it. After every segment (1 s
simulated) the wall clock, the CPU time, the resident memory (VmRSS of this process) and a
fixed probe of the machine's speed are sampled; afterwards every message of every file is
read back from the data (:mod:`vib_twin.bench.mcap_scan`). Not part of the default or quick
benchmark run, nor of CI.

Figures (each with its target, the verdict computed):

* ``durability_step_rate_flatness``: control periods per wall second over the last tenth of
  the run against the first tenth (the baseline; the first segment, which also opens the
  bag, left out), medians of the per-segment rates: ratio >= 0.9. A leak or a growing
  per-step cost (an index, a list scanned per message) shows as a falling rate. The note has
  the same per CPU second and per unit of the probe's speed, to tell a busy machine from a
  slower program.
* ``durability_steps_per_s``: the whole run's control periods per wall second; >= 10,000 is
  faster than the rig runs in real time.
* ``durability_memory_growth_mb``: the largest VmRSS of the last tenth minus VmRSS at the end
  of the first tenth: < 20 MB. Why 20 MB: an hour is 36 M control periods and 119 M
  messages, so keeping anything per step or per message grows by hundreds of MB, and keeping
  anything per segment (3,600 of them, each ~7 MB of columns and encoded messages) by more;
  20 MB stays clear of the allocator's noise (2-3 MB measured over a 3 min run) while any
  such leak is far above it.
* ``durability_bag_longest_file_s``: the longest span (last - first stamp) of any file:
  < S (the writer closes a file before the message that would stretch it to S).
* ``durability_bag_file_count_error``: files against the count the split rule gives
  (:func:`expected_files`; a duration that is a multiple of S opens one more file for the
  last instant): < 1, i.e. exact.
* ``durability_bag_message_errors``: messages missing or extra per topic against the run's
  own count (control periods + 1, the 1 kHz topics, the config once) plus intervals between
  consecutive messages of a topic that are not its period (a gap, a duplicate, a message out
  of order): < 1, i.e. none.
"""

from __future__ import annotations

import itertools
import math
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vib_twin.bag import metadata
from vib_twin.bag.run_writer import write_run
from vib_twin.bag.writer import BagWriter, Storage
from vib_twin.bench.figures import Check, Figure, figure
from vib_twin.bench.mcap_scan import FileScan
from vib_twin.config import as_float
from vib_twin.errors import VibTwinError
from vib_twin.ros_interface import CONFIG_TOPIC
from vib_twin.runs import Segment
from vib_twin.systems import get_system, load_values
from vib_twin.systems.reflexion_joint import (
    ACTUATOR_STATE_TOPIC,
    ACTUATOR_WRENCH_TOPIC,
    CLOCK_TOPIC,
    CONSTRAINT_TOPIC,
    CONTROLLER_NODE,
    JOINT_TOPIC,
    REFERENCE_TOPIC,
    ReflexionJointTwin,
)

DEFAULT_HOURS = 1.0
DEFAULT_SPLIT_S = 60.0
SEGMENT_S = 1.0
FLATNESS_TARGET = 0.9
REAL_TIME_STEPS = 10_000.0  # control periods per second of the rig (1e-4 s)
MEMORY_GROWTH_MB = 20.0


def rss_bytes() -> int:
    """This process's resident set (VmRSS of /proc/self/status)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise VibTwinError("/proc/self/status has no VmRSS line; the benchmark needs Linux")


def probe() -> tuple[float, float]:
    """Wall and CPU seconds of a fixed pure-Python workload (~4 ms on an idle core): the
    machine's speed right now, to tell a slower run from a busier machine (the wall time
    counts other processes on the core, the CPU time a shared core's slower cycles)."""
    wall, cpu = time.perf_counter(), time.process_time()
    total = 0
    for i in range(100_000):
        total += i * i
    return time.perf_counter() - wall, time.process_time() - cpu


@dataclass(frozen=True)
class Sample:
    steps: int  # control periods done
    wall_s: float  # the run's own time: the probes left out
    cpu_s: float
    rss: int  # bytes
    probe_wall_s: float  # the probe run right after this sample
    probe_cpu_s: float


@dataclass
class Samples:
    """One sample after every segment, from the start of the stream."""

    wall0: float = field(default_factory=time.perf_counter)
    cpu0: float = field(default_factory=time.process_time)
    probe_wall: float = 0.0  # wall and CPU time spent in the probes so far
    probe_cpu: float = 0.0
    steps: int = 0
    taken: list[Sample] = field(default_factory=list)

    def after(self, segment: Segment, writer: BagWriter) -> None:
        self.steps += segment.steps
        wall, cpu = time.perf_counter() - self.wall0, time.process_time() - self.cpu0
        probe_wall, probe_cpu = probe()
        self.taken.append(
            Sample(
                self.steps,
                wall - self.probe_wall,
                cpu - self.probe_cpu,
                rss_bytes(),
                probe_wall,
                probe_cpu,
            )
        )
        self.probe_wall += probe_wall
        self.probe_cpu += probe_cpu

    def at_fraction(self, fraction: float) -> int:
        """Index of the first sample at or past this fraction of the steps."""
        goal = fraction * self.taken[-1].steps
        return next(i for i, s in enumerate(self.taken) if s.steps >= goal)


def _rates(samples: list[Sample], cpu: bool, per_probe: bool) -> list[float]:
    """Control periods per second of each segment between consecutive samples (times the
    probe's time after it when ``per_probe``); a segment too short to time is left out."""
    rates = []
    for a, b in itertools.pairwise(samples):
        elapsed = (b.cpu_s - a.cpu_s) if cpu else (b.wall_s - a.wall_s)
        if elapsed > 0:
            scale = (b.probe_cpu_s if cpu else b.probe_wall_s) if per_probe else 1.0
            rates.append((b.steps - a.steps) / elapsed * scale)
    return rates


def _rate(samples: list[Sample], cpu: bool = False) -> float:
    """The median of the segments' rates: a stall of the machine (another process on the
    core) moves a mean, not the median."""
    rates = _rates(samples, cpu, per_probe=False)
    return float(np.median(rates)) if rates else math.nan


def _speed_rate(samples: list[Sample], cpu: bool = False) -> float:
    """:func:`_rate` times the probe's time: control periods per probe-equivalent of work,
    flat over a run whose own cost per step is flat, however busy the machine."""
    rates = _rates(samples, cpu, per_probe=True)
    return float(np.median(rates)) if rates else math.nan


@dataclass
class TopicCheck:
    """Counted while every file is read: messages and off-period intervals of one topic."""

    period_ns: int
    count: int = 0
    irregular: int = 0
    last_ns: int | None = None


@dataclass(frozen=True)
class BagCheck:
    files: int
    longest_file_s: float
    counts: dict[str, int]
    irregular: dict[str, int]
    read_s: float


def check_bag(bag: Path, periods: dict[str, int]) -> BagCheck:
    """Read every message of every file (metadata order) back from the data."""
    started = time.perf_counter()
    names = [str(p) for p in metadata.read(bag)["relative_file_paths"]]
    topics = {t: TopicCheck(p) for t, p in periods.items()}
    longest = 0
    for name in names:
        scan = FileScan(bag / name)
        lo, hi = None, None
        for channel_id, times in scan.chunks():
            if not len(times):
                continue
            stamps = times.astype(np.int64)
            first, last = int(stamps[0]), int(stamps[-1])
            lo = min(int(stamps.min()), lo if lo is not None else first)
            hi = max(int(stamps.max()), hi if hi is not None else last)
            topic = topics.setdefault(scan.topics[channel_id], TopicCheck(0))
            if topic.last_ns is not None and first - topic.last_ns != topic.period_ns:
                topic.irregular += 1
            topic.irregular += int(np.count_nonzero(np.diff(stamps) != topic.period_ns))
            topic.last_ns = last
            topic.count += len(stamps)
        if lo is not None and hi is not None:
            longest = max(longest, hi - lo)
    return BagCheck(
        len(names),
        longest * 1e-9,
        {t: c.count for t, c in topics.items()},
        {t: c.irregular for t, c in topics.items()},
        time.perf_counter() - started,
    )


def _run(values: dict[str, Any], bag: Path, split_ns: int) -> tuple[Samples, int]:
    """The streamed yaw test into ``bag``, sampled after every segment; the message count."""
    system = get_system("reflexion_joint")
    run = system.run(values, SEGMENT_S)  # loads the compiled kernels
    types = {spec.name: spec.msgtype for spec in system.topics()}
    samples = Samples()
    count = write_run(
        bag, run, types, set(types), Storage.MCAP, True, split_ns, after_segment=samples.after
    )
    return samples, count


def _rate_figures(samples: Samples, twin: ReflexionJointTwin, hours: float) -> list[Figure]:
    taken = samples.taken
    tenth, last_tenth = samples.at_fraction(0.1), samples.at_fraction(0.9)
    # the first tenth from the end of the first segment (which also opens the bag)
    first = taken[: max(tenth, 1) + 1]
    last = taken[min(last_tenth, len(taken) - 2) :]
    early, late = _rate(first), _rate(last)
    early_cpu, late_cpu = _rate(first, cpu=True), _rate(last, cpu=True)
    # per unit of the machine's speed at the time: flat unless the program slows down
    wall_speed = _speed_rate(last) / _speed_rate(first)
    cpu_speed = _speed_rate(last, cpu=True) / _speed_rate(first, cpu=True)
    tenths = [taken[samples.at_fraction(k / 10)] for k in range(11)]
    per_tenth = [f"{_rate([a, b], cpu=True):,.0f}" for a, b in itertools.pairwise(tenths)]
    d = taken[-1]
    overall = d.steps / d.wall_s
    run = (
        f"{hours:g} h simulated ({twin.steps:,} control periods) in {d.wall_s:.0f} s wall, "
        f"{d.cpu_s:.0f} s CPU"
    )
    return [
        figure(
            "durability_step_rate_flatness",
            late,
            "steps/s",
            FLATNESS_TARGET,
            Check.RATIO_AT_LEAST,
            baseline=early,
            baseline_label="the first tenth of the same run",
            note=f"last tenth {late:,.0f} vs first tenth {early:,.0f} control periods per "
            f"wall s, medians over segments; per CPU s {late_cpu:,.0f} vs {early_cpu:,.0f} "
            f"({late_cpu / early_cpu:.2f}); against a fixed probe's speed after every segment "
            f"(what a busy machine changes) {wall_speed:.2f} per wall s, {cpu_speed:.2f} per "
            f"CPU s; per CPU s in each tenth: {', '.join(per_tenth)}; {run}",
        ),
        figure(
            "durability_steps_per_s",
            overall,
            "steps/s",
            REAL_TIME_STEPS,
            Check.VALUE_AT_LEAST,
            note=f"{overall / REAL_TIME_STEPS:.2f}x real time (10 kHz control); {run}",
        ),
    ]


def _memory_figure(samples: Samples) -> Figure:
    taken, mb = samples.taken, 1024**2
    tenth, last_tenth = samples.at_fraction(0.1), samples.at_fraction(0.9)
    growth = (max(s.rss for s in taken[last_tenth:]) - taken[tenth].rss) / mb
    marks = [taken[samples.at_fraction(k / 10)].rss / mb for k in range(1, 11)]
    return figure(
        "durability_memory_growth_mb",
        growth,
        "MB",
        MEMORY_GROWTH_MB,
        Check.VALUE_BELOW,
        note=f"VmRSS at the end of each tenth: {', '.join(f'{m:.0f}' for m in marks)} MB; "
        f"peak {max(s.rss for s in taken) / mb:.0f} MB",
    )


def expected_files(last_ns: int, control_ns: int, split_ns: int) -> int:
    """Files of a run stamped every control period from 0 to ``last_ns``: each file begins
    at the first period at or past its predecessor's start + ``split_ns``."""
    files, start = 1, 0
    while True:
        start = -(-(start + split_ns) // control_ns) * control_ns
        if start > last_ns:
            return files
        files += 1


def _bag_figures(
    bag: Path, values: dict[str, Any], twin: ReflexionJointTwin, split_s: float, count: int
) -> list[Figure]:
    # each topic's period and count: every control period, every output sample, every
    # reference period (never shorter than a control period), the latched config once
    reference_rate = as_float(values, f"{CONTROLLER_NODE}.reference_rate")
    ref_ns = max(round(1e9 / reference_rate), twin.control_ns)
    out_ns = twin.control_ns * twin.joint_decimation
    last_ns = twin.steps * twin.control_ns
    periods, expected = {CONFIG_TOPIC: 0}, {CONFIG_TOPIC: 1}
    for topics, period in (
        ((CLOCK_TOPIC, ACTUATOR_STATE_TOPIC, ACTUATOR_WRENCH_TOPIC), twin.control_ns),
        ((JOINT_TOPIC, CONSTRAINT_TOPIC), out_ns),
        ((REFERENCE_TOPIC,), ref_ns),
    ):
        for topic in topics:
            periods[topic], expected[topic] = period, last_ns // period + 1
    check = check_bag(bag, periods)
    errors = sum(abs(check.counts.get(t, 0) - n) for t, n in expected.items())
    errors += sum(n for t, n in check.counts.items() if t not in expected)
    errors += sum(check.irregular.values())
    files = expected_files(last_ns, twin.control_ns, round(split_s * 1e9))
    size = sum(p.stat().st_size for p in bag.iterdir())
    return [
        figure(
            "durability_bag_longest_file_s",
            check.longest_file_s,
            "s",
            split_s,
            Check.VALUE_BELOW,
            note=f"the longest of {check.files} files (last - first stamp); split every "
            f"{split_s:g} s of bag time; {size / 1e9:.2f} GB (zstd chunks)",
        ),
        figure(
            "durability_bag_file_count_error",
            float(abs(check.files - files)),
            "files",
            1.0,
            Check.VALUE_BELOW,
            note=f"{check.files} files, expected {files} (a file per {split_s:g} s from 0; the "
            "last instant opens one more when the duration is a multiple)",
        ),
        figure(
            "durability_bag_message_errors",
            float(errors),
            "messages",
            1.0,
            Check.VALUE_BELOW,
            note=f"read back {sum(check.counts.values()):,} of {count:,} messages written in "
            f"{check.read_s:.0f} s (every chunk of every file, bench/mcap_scan.py); missing, "
            f"extra and off-period intervals; per topic {check.counts}, expected {expected}; "
            f"off-period intervals {check.irregular}",
        ),
    ]


def durability_figures(hours: float, split_s: float, bag: Path) -> list[Figure]:
    duration = hours * 3600.0
    if not (math.isfinite(hours) and duration >= 3 * SEGMENT_S):
        raise VibTwinError(
            f"--hours {hours!r}: the simulated duration must be at least {3 * SEGMENT_S:g} s "
            f"({3 * SEGMENT_S / 3600:.2g} h: three segments)"
        )
    if not (math.isfinite(split_s) and split_s > 0):
        raise VibTwinError(f"--split {split_s!r}: the bag time per file must be > 0 s")
    system = get_system("reflexion_joint")
    values = load_values(system, None, {"scenario": "yaw_test", "duration": duration})
    twin = ReflexionJointTwin(values)
    samples, count = _run(values, bag, round(split_s * 1e9))
    return [
        *_rate_figures(samples, twin, hours),
        _memory_figure(samples),
        *_bag_figures(bag, values, twin, split_s, count),
    ]


def durability_run(hours: float | None, split_s: float | None, bag: Path | None) -> list[Figure]:
    """The figures; the bag in ``bag`` (kept), else in a temporary directory (removed)."""
    hours = DEFAULT_HOURS if hours is None else hours
    split_s = DEFAULT_SPLIT_S if split_s is None else split_s
    if bag is not None:
        if bag.exists():
            raise VibTwinError(f"--bag {bag} exists already; choose a new directory")
        return durability_figures(hours, split_s, bag)
    work = Path(tempfile.mkdtemp(prefix="vib_twin_durability_"))
    try:
        return durability_figures(hours, split_s, work / "yaw_durability")
    finally:
        shutil.rmtree(work, ignore_errors=True)
