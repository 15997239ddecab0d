"""Live timing of the 1 kHz sim nodes (issue 6): late publishes, period jitter, zero loss.

Each sim node runs at real-time factor 1, ``rate_hz`` 1000, for the run's duration (60 s
full, 10 s ``--quick``, ~1 s ``--tiny``) in a private ROS domain while ``bag_recorder``
records all its topics: ``cab_seat_sim``, and ``isolation_table_sim`` with
``stage_trajectory`` (as ``launch/isolation_table.sh``). What is measured, per node:

* **publish time** of sample k: the DDS source timestamp of its ``/clock`` message (the
  first the node publishes per sample; the others follow within ~0.2 ms), i.e. the
  instant the middleware's writer took it (``rmw`` message info), read by an independent
  probe subscriber (this module's ``probe``; on ``/clock`` only, so it adds one reader of
  one topic, not a second recorder's load; started first, the recorder after it has found
  the sim, and the sim waits for the recorder, so it sees every sample). Sample k is
  *scheduled* at t0 + k / rate_hz: k from the header stamp (sample k is stamped
  k / rate_hz), t0 the run's smallest (source time - stamp), so lateness =
  (source - stamp) - min(source - stamp) >= 0.
* **late**: published more than X = one period (1 ms) after its scheduled time. One
  period, because only then does a consumer that samples the stream at 1 kHz find a slot
  empty (the sample is a whole tick late); below it the sample still lands in its tick,
  which is the most a 1 kHz schedule can promise on a general-purpose kernel.
* **period jitter** = |interval between consecutive publishes (samples k, k + 1) - 1 ms|;
  p99 (the figure) and max over the run.
* **loss**: every sample the node reports (``scenario done: N samples``) must be in the
  bag on every topic, stamps exactly 0 .. N-1 periods (counts and stamps checked).

The machine's **floor**, the baseline of the lateness figure: the nodes' own deadline loop
(``run_on_deadlines``) with no work and no ROS, run beside the node from its first sample
(the probe's first /clock) to its last, one SCHED_FIFO priority above it, so it waits for
the machine alone (the kernel, other processes' non-preemptible sections, the recorder's
writes, the hypervisor) and never for the node. It is late only when the machine is; the
node's late share must stay within twice the floor's plus 0.1 percentage point (a node
woken late also publishes the following samples late until it has caught up, which the
idle loop, with nothing to catch up, never does).

Quoted in the notes beside them: the same lateness and jitter of every topic from the
**recorder's receive (log) times** in the bag (Fast DDS' reception timestamp: publish +
DDS latency + the recorder process getting a CPU, so end to end), the node's own view (its
``publish timing`` line: monotonic publish instant against its deadline), the floor's
period jitter (beside the jitter figure) and the load average.

``joint_rig_sim`` has no figure here: by default it runs in lockstep with
``yaw_controller`` (no wall clock, each 10 kHz step waits for its command; its speed is the
``lockstep_vs_pingpong`` figure), and its free-running wall-clock mode diverges within
~0.1 s with the paper's gains (a sampled PD with a DDS delay is unstable), so there is no
60 s wall-clock run whose publish timing could be measured.
"""

from __future__ import annotations

import os
import re
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from numpy.typing import NDArray

from vib_twin.bench.figures import Check, Figure, failed, figure
from vib_twin.bench.procs import BenchError, Child, Children, executable
from vib_twin.bench.sizes import Sizes

RATE_HZ = 1000.0
PERIOD_NS = 1_000_000
LATE_AFTER_NS = PERIOD_NS  # X: one period
LATE_MARGIN_PERCENT = 0.1  # percentage point above twice the floor's late share
JITTER_MARGIN_MS = 0.1  # ms above twice the floor's p99 period jitter
CAB_TOPICS = ("/clock", "/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts")
TABLE_TOPICS = ("/clock", "/table/imu", "/table/joint_states")
STAGE_TOPIC = "/xy_stage/joint_states"
TOPIC_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/seat/imu": "sensor_msgs/msg/Imu",
    "/cab/imu": "sensor_msgs/msg/Imu",
    "/cab/joint_states": "sensor_msgs/msg/JointState",
    "/cab/mounts": "sensor_msgs/msg/JointState",
    "/table/imu": "sensor_msgs/msg/Imu",
    "/table/joint_states": "sensor_msgs/msg/JointState",
    STAGE_TOPIC: "sensor_msgs/msg/JointState",
}
TABLE_SCENARIO = "lcd_inspection_diagonal"
CAB_SCENARIO = "bumps_both_sides_4p4kmh"
SAMPLES_LINE = re.compile(r"scenario done: (\d+) samples")
NODE_TIMING_LINE = re.compile(r"publish timing: ([^\n]*)")
PROBE_QUEUE = 10000  # per topic, like the recorder: 10 s at 1 kHz
PROBE_MATCHED = "jitter probe: every topic has a publisher"
PROBE_FIRST = "jitter probe: first sample"
FLOOR_LINE = re.compile(
    r"publish timing: (\d+) samples, (\d+) late .*?period jitter p99 ([\d.]+) ms[^;]*; (.*)"
)


@dataclass(frozen=True)
class Stream:
    """One topic: header stamps and the times measured for them (ns), in arrival order."""

    stamp_ns: NDArray[np.int64]
    time_ns: NDArray[np.int64]


def _stamp(data: bytes) -> int:
    """The leading builtin_interfaces/Time of a CDR message (Imu, JointState and Clock all
    start with it), without deserializing the rest."""
    sec, nanosec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


def _stream(stamps: list[int], times: list[int]) -> Stream:
    t = np.array(times, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    return Stream(np.array(stamps, dtype=np.int64)[order], t[order])


def read_bag_streams(bag: Path, topics: tuple[str, ...]) -> dict[str, Stream]:
    """Header stamps and receive (log) times of the bag's messages on ``topics``."""
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BenchError(f"bag {bag} has no .mcap file")
    stamps: dict[str, list[int]] = {t: [] for t in topics}
    times: dict[str, list[int]] = {t: [] for t in topics}
    for file in files:
        with file.open("rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(topics=list(topics)):
                stamps[channel.topic].append(_stamp(message.data))
                times[channel.topic].append(message.log_time)
    return {t: _stream(stamps[t], times[t]) for t in topics}


def read_probe_streams(file: Path, topics: tuple[str, ...]) -> dict[str, Stream]:
    """Header stamps and DDS source timestamps the probe saved (``probe``)."""
    with np.load(file) as data:
        rows = {t: data[f"arr_{i + 1}"] for i, t in enumerate(data["arr_0"].tolist())}
    missing = [t for t in topics if t not in rows]
    if missing:
        raise BenchError(f"probe file {file} has no {missing}")
    return {t: _stream(rows[t][:, 0].tolist(), rows[t][:, 1].tolist()) for t in topics}


@dataclass(frozen=True)
class Timing:
    """Lateness, jitter and counts of one node's streams."""

    topics: int
    expected: int  # samples per topic the node published
    measured: int  # messages timed, over the topics
    lost: int  # expected * topics - distinct on-grid samples seen
    late: int
    late_percent: float
    lateness_p99_ms: float
    lateness_max_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float
    worst_topic: str  # the topic with the largest p99 jitter
    worst_topic_p99_ms: float
    span_s: float  # first to last time

    def summary(self) -> str:
        return (
            f"{self.late}/{self.measured} late ({self.late_percent:.3g} %), lateness p99 "
            f"{self.lateness_p99_ms:.3f} ms max {self.lateness_max_ms:.2f} ms, jitter p99 "
            f"{self.jitter_p99_ms:.3f} ms max {self.jitter_max_ms:.2f} ms (worst topic "
            f"{self.worst_topic} p99 {self.worst_topic_p99_ms:.3f} ms)"
        )


def timing(
    streams: dict[str, Stream],
    expected: int,
    period_ns: int = PERIOD_NS,
    late_after_ns: int = LATE_AFTER_NS,
) -> Timing:
    """Lateness, jitter and loss of one node's topics (see the module docstring)."""
    lost = 0
    measured = 0
    offsets = []
    jitters = []
    worst, worst_p99 = "", 0.0
    for topic, s in streams.items():
        measured += s.stamp_ns.size
        on_grid = s.stamp_ns[(s.stamp_ns % period_ns == 0) & (s.stamp_ns >= 0)]
        k = np.unique(on_grid // period_ns)
        if k.size < s.stamp_ns.size or np.any(k >= expected):
            raise BenchError(
                f"{topic}: {s.stamp_ns.size} messages for {k.size} distinct on-grid samples "
                f"of {expected}: another graph publishes in this ROS domain?"
            )
        lost += expected - int(np.count_nonzero(k < expected))
        if s.stamp_ns.size == 0:
            continue
        offsets.append(s.time_ns - s.stamp_ns)
        consecutive = np.diff(s.stamp_ns) == period_ns  # not across a lost sample
        if np.any(consecutive):
            j = np.abs(np.diff(s.time_ns)[consecutive] - period_ns) * 1e-6
            jitters.append(j)
            p99 = float(np.percentile(j, 99))
            if p99 >= worst_p99:
                worst, worst_p99 = topic, p99
    if not offsets:
        raise BenchError(f"none of the node's messages were seen on {sorted(streams)}")
    offset = np.concatenate(offsets)
    lateness = offset - offset.min()
    late = int(np.count_nonzero(lateness > late_after_ns))
    jitter = np.concatenate(jitters) if jitters else np.zeros(1)
    first = min(int(s.time_ns[0]) for s in streams.values() if s.time_ns.size)
    last = max(int(s.time_ns[-1]) for s in streams.values() if s.time_ns.size)
    return Timing(
        topics=len(streams),
        expected=expected,
        measured=measured,
        lost=lost,
        late=late,
        late_percent=100.0 * late / max(offset.size, 1),
        lateness_p99_ms=float(np.percentile(lateness, 99)) * 1e-6,
        lateness_max_ms=float(lateness.max()) * 1e-6,
        jitter_p99_ms=float(np.percentile(jitter, 99)),
        jitter_max_ms=float(jitter.max()),
        worst_topic=worst,
        worst_topic_p99_ms=worst_p99,
        span_s=(last - first) * 1e-9,
    )


# ---------------------------------------------------------------------------- the probe


def probe(out: Path, topics: list[str]) -> int:
    """Subscribe to ``topics`` (raw, reliable) and save, per message, the header stamp and
    the DDS source timestamp (the writer's publish instant) to ``out`` (.npz) on SIGINT."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from vib_twin.nodes.common import StopFlag, init_ros
    from vib_twin.nodes.take import Inbox
    from vib_twin.ros_interface import message_class

    stop = StopFlag()
    init_ros(None)
    node = Node("jitter_probe")
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=PROBE_QUEUE,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    subs = [
        node.create_subscription(message_class(TOPIC_TYPES[t]), t, lambda *_: None, qos, raw=True)
        for t in topics
    ]
    inbox = Inbox(node, subs)
    rows: list[list[int]] = [[] for _ in topics]
    matched = first = False
    last_check = 0.0

    def drain() -> int:
        taken = 0
        for i in range(len(subs)):
            sources, datas = inbox.take_queued(i, PROBE_QUEUE, stamp="source_timestamp")
            for data, source in zip(datas, sources, strict=True):
                rows[i] += (_stamp(data), int(source))
            taken += len(datas)
        return taken

    while not stop.requested:
        if not matched and time.monotonic() - last_check > 0.05:
            last_check = time.monotonic()
            matched = all(node.count_publishers(t) >= 1 for t in topics)
            if matched:
                print(PROBE_MATCHED, flush=True)
        if drain() == 0:
            inbox.wait(0.05)
        elif not first:
            first = True
            print(PROBE_FIRST, flush=True)
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline and drain():
        pass
    arrays = [np.array(r, dtype=np.int64).reshape(-1, 2) for r in rows]
    np.savez(out, np.array(topics), *arrays)  # arr_0: the topics, arr_i: topic i - 1
    node.destroy_node()
    return 0


def _start_probe(children: Children, out: Path, topics: tuple[str, ...]) -> Child:
    return children.start(
        "jitter_probe", [sys.executable, "-m", "vib_twin.bench.jitter", "probe", str(out), *topics]
    )


def _wait_matched(probe_child: Child, timeout_s: float = 30.0) -> None:
    """Until the probe has discovered a publisher on each of its topics. The recorder is
    started after it, and the sim waits for the recorder: so the probe sees sample 0 on."""
    deadline = time.monotonic() + timeout_s
    while PROBE_MATCHED not in probe_child.stdout():
        if probe_child.poll() is not None or time.monotonic() > deadline:
            raise BenchError(f"the probe found no publishers: {probe_child.tail()}")
        time.sleep(0.05)


# ---------------------------------------------------------------------------- the runs


def _load() -> str:
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except (OSError, IndexError):
        return "?"


def _sim_args(duration_s: float, *extra: str) -> list[str]:
    args = ["--ros-args"]
    for p in (
        "real_time_factor:=1.0",
        f"rate_hz:={RATE_HZ}",
        "wait_for_subscribers:=1",  # the recorder (the probe, on /clock, starts first)
        f"duration:={duration_s}",
        "wait_timeout:=30.0",
        *extra,
    ):
        args += ["-p", p]
    return args


@dataclass(frozen=True)
class LiveRun:
    node: str
    duration_s: float
    published: Timing  # DDS source timestamps (the probe)
    received: Timing  # the recorder's receive times (the bag)
    node_view: str  # the node's own ``publish timing`` line
    extra: str  # further streams of the run (the stage setpoints)
    load: str  # 1-min load average before -> after
    floor: Floor  # the idle deadline loop beside it, over the same window
    missing: str  # which samples the bag lacks, per topic ("" when none)


def _finish(sim: Child, recorder: Child, probe_child: Child, label: str) -> tuple[int, str]:
    """Stop the recorder and the probe (SIGINT: they drain and save); the sample count and
    the node's own timing line."""
    for child in (probe_child, recorder):
        child.stop(grace_s=10.0)
        if child.result is None or child.result.returncode != 0:
            raise BenchError(f"{child.label} failed: {child.tail()}")
    text = sim.stderr() + sim.stdout()
    match = SAMPLES_LINE.search(text)
    if match is None:
        raise BenchError(f"{label} did not report its sample count: {sim.tail()}")
    own = NODE_TIMING_LINE.search(text)
    return int(match.group(1)), own.group(1).strip() if own else "not reported"


def _wait_line(child: Child, line: str, timeout_s: float) -> None:
    """Until ``child`` printed ``line`` on stdout (or ended: the caller checks how)."""
    deadline = time.monotonic() + timeout_s
    while line not in child.stdout():
        if child.poll() is not None:
            return
        if time.monotonic() > deadline:
            raise BenchError(f"{child.label} never printed {line!r}: {child.tail()}")
        time.sleep(0.005)


@dataclass(frozen=True)
class Floor:
    """The idle deadline loop run beside a node, over the node's publishing window."""

    samples: int
    late: int
    jitter_p99_ms: float
    scheduling: str

    @property
    def late_percent(self) -> float:
        return 100.0 * self.late / max(self.samples, 1)

    def describe(self) -> str:
        return (
            f"{self.late}/{self.samples} late ({self.late_percent:.3g} %), period jitter p99 "
            f"{self.jitter_p99_ms:.3f} ms; {self.scheduling}"
        )


def floor_priority() -> int:
    """One above the nodes' SCHED_FIFO priority (0: the nodes run at normal priority), so
    the floor waits for the machine only, never for the node it runs beside."""
    from vib_twin.nodes.common import DEFAULT_REALTIME_PRIORITY, REALTIME_ENV

    try:
        node = int(os.environ.get(REALTIME_ENV, str(DEFAULT_REALTIME_PRIORITY)))
    except ValueError:
        return 0
    return min(node + 1, os.sched_get_priority_max(os.SCHED_FIFO)) if node > 0 else 0


class FloorRun:
    """The floor child of one node run: started with the node (it waits for a go file),
    set going at the node's first sample (seen by the probe, within ~10 ms), it runs as
    many samples as the node."""

    def __init__(self, children: Children, work: Path, duration_s: float) -> None:
        self.go = work / "floor_go"
        argv = [sys.executable, "-m", "vib_twin.bench.jitter", "floor", str(duration_s)]
        argv += ["--start-file", str(self.go), "--priority", str(floor_priority())]
        self.child = children.start("floor", argv)

    def start_with(self, probe_child: Child, timeout_s: float) -> None:
        _wait_line(probe_child, PROBE_FIRST, timeout_s)
        self.go.touch()

    def stop(self, timeout_s: float) -> Floor:
        self.child.wait(timeout_s)
        self.child.stop()
        result = self.child.result
        match = FLOOR_LINE.search(result.stdout if result else "")
        if result is None or result.returncode != 0 or match is None:
            raise BenchError(f"the floor loop failed: {self.child.tail()}")
        samples = int(match.group(1))
        if samples < 1:
            raise BenchError("the floor loop measured no sample (its node never started?)")
        return Floor(samples, int(match.group(2)), float(match.group(3)), match.group(4))


def _run_node(
    children: Children,
    work: Path,
    sim: Child,
    probe_child: Child,
    recorder_argv: list[str],
    duration_s: float,
) -> tuple[Child, Floor]:
    """The common part of a node's run, once the sim (and what it needs) is started: the
    recorder after the probe found the sim, the floor from the first sample to the last."""
    floor_run = FloorRun(children, work, duration_s)
    _wait_matched(probe_child)
    recorder = children.start("bag_recorder", recorder_argv)
    floor_run.start_with(probe_child, 60.0)
    done = sim.wait(60.0 + 3.0 * duration_s)
    floor_result = floor_run.stop(30.0)
    if done.returncode != 0:
        raise BenchError(f"{sim.label} exited with status {done.returncode}: {sim.tail()}")
    return recorder, floor_result


def run_cab_seat(duration_s: float, work: Path) -> LiveRun:
    bag, probe_file = work / "cab_seat_live", work / "cab_seat_probe.npz"
    load = _load()
    with Children(work) as children:
        probe_child = _start_probe(children, probe_file, ("/clock",))
        sim = children.start(
            "cab_seat_sim",
            [executable("cab_seat_sim"), *_sim_args(duration_s, f"scenario:={CAB_SCENARIO}")],
        )
        recorder_argv = [executable("bag_recorder"), "-o", str(bag), *CAB_TOPICS]
        recorder, floor_result = _run_node(
            children, work, sim, probe_child, [*recorder_argv, "/vib_twin/config"], duration_s
        )
        samples, own = _finish(sim, recorder, probe_child, "cab_seat_sim")
    received = read_bag_streams(bag, CAB_TOPICS)
    return LiveRun(
        "cab_seat_sim",
        duration_s,
        timing(read_probe_streams(probe_file, ("/clock",)), samples),
        timing(received, samples),
        own,
        "",
        f"{load} -> {_load()}",
        floor_result,
        missing_samples(received, samples),
    )


def run_isolation_table(duration_s: float, work: Path) -> LiveRun:
    """As launch/isolation_table.sh: the sim waits for a subscriber of each stream,
    ``stage_trajectory``'s setpoints too, and only the recorder subscribes to those (the
    probe reads /clock alone: a probe reader of the setpoints let the sim start before the
    recorder had subscribed to them, and a noisy run lost their first seconds)."""
    bag, probe_file = work / "isolation_table_live", work / "isolation_table_probe.npz"
    load = _load()
    scenario = f"scenario:={TABLE_SCENARIO}"
    topics = (*TABLE_TOPICS, STAGE_TOPIC)
    with Children(work) as children:
        probe_child = _start_probe(children, probe_file, ("/clock",))
        stage = children.start(
            "stage_trajectory",
            [executable("stage_trajectory"), "--ros-args", "-p", scenario, "-p",
             f"rate_hz:={RATE_HZ}"],
        )  # fmt: skip
        sim = children.start(
            "isolation_table_sim",
            [executable("isolation_table_sim"), *_sim_args(duration_s, scenario)],
        )
        recorder_argv = [executable("bag_recorder"), "-o", str(bag), *topics]
        recorder, floor_result = _run_node(
            children,
            work,
            sim,
            probe_child,
            [*recorder_argv, "/xy_stage/trajectory", "/vib_twin/config"],
            duration_s,
        )
        time.sleep(0.3)  # the stage answers the last /clock (as launch/isolation_table.sh)
        stage.stop(grace_s=5.0)
        if stage.result is None or stage.result.returncode != 0:
            raise BenchError(f"stage_trajectory failed: {stage.tail()}")
        samples, own = _finish(sim, recorder, probe_child, "isolation_table_sim")
    received = read_bag_streams(bag, topics)
    missing = missing_samples(received, samples)
    stage_rec = timing({STAGE_TOPIC: received.pop(STAGE_TOPIC)}, samples)
    extra = (
        f"stage_trajectory's {STAGE_TOPIC} (published on each /clock it receives, so one "
        f"DDS hop behind the schedule), at the recorder: {stage_rec.late_percent:.3g} % late, "
        f"jitter p99 {stage_rec.jitter_p99_ms:.3f} ms, max {stage_rec.jitter_max_ms:.2f} ms; "
        f"{stage_rec.measured}/{samples} recorded, {stage_rec.lost} lost"
    )
    run = LiveRun(
        "isolation_table_sim",
        duration_s,
        timing(read_probe_streams(probe_file, ("/clock",)), samples),
        timing(received, samples),
        own,
        extra,
        f"{load} -> {_load()}",
        floor_result,
        missing,
    )
    if stage_rec.lost:  # counted in the loss figure
        run = replace(run, received=replace(run.received, lost=run.received.lost + stage_rec.lost))
    return run


def missing_samples(streams: dict[str, Stream], expected: int) -> str:
    """Which samples each topic lacks, as ranges of k (empty when none is missing)."""
    parts = []
    for topic, s in streams.items():
        seen = np.zeros(expected, dtype=bool)
        k = s.stamp_ns // PERIOD_NS
        seen[k[(k >= 0) & (k < expected)]] = True
        gone = np.flatnonzero(~seen)
        if gone.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(gone) > 1)
        starts = np.concatenate([gone[:1], gone[breaks + 1]])
        ends = np.concatenate([gone[breaks], gone[-1:]])
        ranges = [f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts, ends, strict=True)]
        more = f" and {len(ranges) - 4} more" if len(ranges) > 4 else ""
        parts.append(f"{topic} lacks k = {', '.join(ranges[:4])}{more}")
    return "; ".join(parts)


def floor(seconds: float, start_file: Path | None = None, priority: int | None = None) -> str:
    """The nodes' publishing loop (``run_on_deadlines``, same scheduling) with no work and
    no ROS at 1 kHz, from when ``start_file`` exists for ``seconds`` or until SIGINT: what
    this machine allows a deadline loop at best, at SCHED_FIFO ``priority`` if given."""
    from vib_twin.nodes.common import REALTIME_ENV, StopFlag, run_on_deadlines

    if priority is not None:
        os.environ[REALTIME_ENV] = str(priority)
    stop = StopFlag()
    while start_file is not None and not start_file.exists() and not stop.requested:
        time.sleep(0.005)
    samples = int(round(seconds * RATE_HZ)) + 1
    result = run_on_deadlines(_Idle(samples), _NoExecutor(), stop, 1.0 / RATE_HZ, 1.0)
    return result.summary()


class _Idle:
    """A simulation with nothing to publish."""

    def __init__(self, samples: int) -> None:
        self.next_sample = 0
        self.samples = samples

    @property
    def sample_count(self) -> int:
        return self.samples

    def publish_until(self, k_end: int) -> None:
        self.next_sample = min(k_end, self.samples)

    def prepare(self, k: int) -> list[tuple[Any, Any]]:
        return []


class _NoExecutor:
    def spin_once(self, timeout_sec: float = 0.0) -> None:
        pass


# ---------------------------------------------------------------------------- figures

LATE, JITTER, LOST = "late_percent", "p99_jitter_ms", "lost_messages"
NODES = (("cab_seat", run_cab_seat), ("isolation_table", run_isolation_table))


def figure_specs() -> tuple[tuple[str, str, float, Check], ...]:
    specs = []
    for name, _ in NODES:
        specs += [
            (f"live_{name}_{LATE}", "%", LATE_MARGIN_PERCENT, Check.WITHIN_TWICE_FLOOR),
            (f"live_{name}_{JITTER}", "ms", JITTER_MARGIN_MS, Check.WITHIN_TWICE_FLOOR),
            (f"live_{name}_{LOST}", "messages", 1.0, Check.VALUE_BELOW),
        ]
    return tuple(specs)


def node_figures(name: str, run: LiveRun) -> list[Figure]:
    p, r, f = run.published, run.received, run.floor
    head = f"{run.node} at 1 kHz, real-time factor 1, {run.duration_s:g} s, recorded"
    late = figure(
        f"live_{name}_{LATE}",
        p.late_percent,
        "%",
        LATE_MARGIN_PERCENT,
        Check.WITHIN_TWICE_FLOOR,
        baseline=f.late_percent,
        baseline_label="idle deadline loop beside the node, same window (machine floor)",
        note=f"{head}: samples published (DDS source timestamp of /clock, via a probe "
        f"reader) more than 1 period (1 ms) after the schedule t0 + stamp: "
        f"{p.late}/{p.measured}, lateness p99 "
        f"{p.lateness_p99_ms:.3f} ms, max {p.lateness_max_ms:.2f} ms; target: at most "
        f"2 x the floor's + {LATE_MARGIN_PERCENT:g} percentage point = "
        f"{2 * f.late_percent + LATE_MARGIN_PERCENT:.3g} %. Floor (the nodes' deadline loop "
        f"with no work, one SCHED_FIFO priority above the node, run from the node's first "
        f"sample to its last): {f.describe()}. At the recorder (bag receive times, incl. "
        f"DDS latency): {r.late_percent:.3g} % late, max {r.lateness_max_ms:.2f} ms (every "
        f"topic); node's own view: {run.node_view}; load {run.load}",
    )
    jitter = figure(
        f"live_{name}_{JITTER}",
        p.jitter_p99_ms,
        "ms",
        JITTER_MARGIN_MS,
        Check.WITHIN_TWICE_FLOOR,
        baseline=f.jitter_p99_ms,
        baseline_label="p99 period jitter of the idle deadline loop beside the node",
        note=f"|interval between consecutive publishes - 1 ms| (/clock source timestamps): "
        f"p99 {p.jitter_p99_ms:.3f} ms, max {p.jitter_max_ms:.2f} ms (the floor beside it: "
        f"p99 {f.jitter_p99_ms:.3f} ms; target: at most 2 x the floor's + "
        f"{JITTER_MARGIN_MS:g} ms = {2 * f.jitter_p99_ms + JITTER_MARGIN_MS:.3g} ms); of the "
        f"recorder's "
        f"receive intervals over {r.topics} topics: p99 {r.jitter_p99_ms:.3f} ms, max "
        f"{r.jitter_max_ms:.2f} ms (worst topic {r.worst_topic} p99 "
        f"{r.worst_topic_p99_ms:.3f} ms)",
    )
    extra = f"; {run.extra}" if run.extra else ""
    missing = f"; {run.missing}" if run.missing else ""
    lost = figure(
        f"live_{name}_{LOST}",
        float(r.lost),
        "messages",
        1.0,
        Check.VALUE_BELOW,
        note=f"{r.measured}/{r.expected * r.topics} messages in the bag ({r.expected} samples "
        f"x {r.topics} topics, stamps checked), {r.lost} lost{missing}; the probe saw "
        f"{p.measured}{extra}"
        + (
            ""
            if name != "isolation_table"
            else "; joint_rig_sim has no live-timing figure: it runs in lockstep with "
            "yaw_controller (no wall clock; see lockstep_vs_pingpong) and free-running it "
            "diverges within ~0.1 s at the paper's gains"
        ),
    )
    return [late, jitter, lost]


def jitter_figures(sizes: Sizes, work: Path) -> list[Figure]:
    """The group of :mod:`vib_twin.bench.commands`: both nodes; one that fails is NaN."""
    figures: list[Figure] = []
    specs = figure_specs()
    for i, (name, run_node) in enumerate(NODES):
        folder = work / name
        folder.mkdir()
        try:
            run = _run_checked(run_node, sizes.live_jitter_duration_s, folder)
            figures += node_figures(name, run)
        except Exception as exc:  # the other node is still measured
            detail = f"{type(exc).__name__}: {exc}"
            figures += [failed(*spec[:3], spec[3], detail) for spec in specs[3 * i : 3 * i + 3]]
    return figures


def _run_checked(run_node: Callable[[float, Path], LiveRun], seconds: float, work: Path) -> LiveRun:
    run = run_node(seconds, work)
    if run.received.expected < 1:
        raise BenchError(f"{run.node} published no samples")
    return run


def main(argv: list[str] | None = None) -> None:
    """``python -m vib_twin.bench.jitter cab|table SECONDS [WORK_DIR]``: one run, printed;
    ``python -m vib_twin.bench.jitter floor SECONDS [--start-file F] [--priority P]``: the floor;
    ``python -m vib_twin.bench.jitter probe OUT.npz TOPIC ...``: the probe (a child of the runs)."""
    import tempfile

    args = sys.argv[1:] if argv is None else argv
    if args[0] == "probe":
        sys.exit(probe(Path(args[1]), args[2:]))
    which, seconds = args[0], float(args[1])
    if which == "floor":
        options = dict(zip(args[2::2], args[3::2], strict=False))
        start = options.get("--start-file")
        priority = options.get("--priority")
        print(
            floor(
                seconds,
                None if start is None else Path(start),
                None if priority is None else int(priority),
            )
        )
        return
    with tempfile.TemporaryDirectory(prefix="vib_twin_jitter_") as tmp:
        work = Path(args[2]) if len(args) > 2 else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        run = (run_cab_seat if which == "cab" else run_isolation_table)(seconds, work)
    print(f"{run.node} {run.duration_s:g} s, load {run.load}")
    print(f"  published (DDS source time): {run.published.summary()}")
    print(f"  received (bag log time):     {run.received.summary()}")
    print(f"  counts: {run.received.measured}/{run.received.expected * run.received.topics}")
    print(f"  in the bag, {run.received.lost} lost; probe saw {run.published.measured}")
    print(f"  node: {run.node_view}")
    print(f"  floor beside it: {run.floor.describe()}")
    if run.extra:
        print(f"  {run.extra}")


if __name__ == "__main__":
    main()
