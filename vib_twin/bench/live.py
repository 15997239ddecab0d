"""Figures over DDS: the recorder against the bare rclpy take loop fed by the same
publisher, the rig/controller lockstep against a bare ping-pong. Each run in its own
private ROS domain."""

from __future__ import annotations

import math
import re
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from vib_twin.bag.reader import Bag
from vib_twin.bag.writer import BagWriter
from vib_twin.bench.figures import Check, Figure, figure
from vib_twin.bench.procs import BenchError, Child, Children, Finished, executable, run_once
from vib_twin.bench.publisher import thread_cpu
from vib_twin.bench.sizes import Sizes
from vib_twin.nodes.bag_recorder import QUEUE_DEPTH

CAB_TOPICS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"]
LOCKSTEP_LINE = re.compile(r"yaw test done: (\d+) steps in ([\d.]+) s \((\d+) steps/s\)")
PINGPONG_LINE = re.compile(r"pingpong: (\d+) round trips in ([\d.]+) s")


def _mcap_files(bag: Path) -> list[Path]:
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BenchError(f"bag {bag} has no .mcap file")
    return files


def _receive_span_ns(bag: Path) -> tuple[int, int]:
    """First and last log (receive) time of the bag's messages."""
    first, last = None, None
    for file in _mcap_files(bag):
        with file.open("rb") as stream:
            summary = make_reader(stream).get_summary()
        if summary is None or summary.statistics is None:
            raise BenchError(f"{file}: no MCAP summary (was the recorder killed?)")
        s = summary.statistics
        first = s.message_start_time if first is None else min(first, s.message_start_time)
        last = s.message_end_time if last is None else max(last, s.message_end_time)
    assert first is not None and last is not None
    return first, last


def _raw_messages(bag: Path) -> list[tuple[str, str, int, bytes]]:
    out = []
    for file in _mcap_files(bag):
        with file.open("rb") as stream:
            for schema, channel, message in make_reader(stream).iter_messages():
                name = schema.name if schema is not None else ""
                out.append((channel.topic, name, message.log_time, message.data))
    return out


def bare_write_rate(messages: list[tuple[str, str, int, bytes]], out: Path) -> float:
    """Messages per second of a plain BagWriter loop over the given serialized messages."""
    start = time.perf_counter()
    with BagWriter(out) as writer:
        for topic, msgtype, ns, data in messages:
            if not writer.has_topic(topic):
                writer.add_topic(topic, msgtype)
            writer.write(topic, ns, data)
    return len(messages) / (time.perf_counter() - start)


RECORDER_MESSAGES_PER_S = 30_000  # messages per run per second of sizes.recorder_duration_s
RECORDER_TARGET = 0.8  # of the bare take loop's zero-loss rate
RATE_STEP = 0.9  # a run that lost messages is repeated at this fraction of what it published
SOURCE_S = 1.0  # s of cab_seat output (5 messages per ms) the publisher cycles through
SETTLED_S = 0.8  # the bag stopped growing this long (flushes: 0.5 s): all of it is written
START_LINE = re.compile(r"publish: start")
PUBLISH_LINE = re.compile(
    r"publish: (\d+) messages in ([\d.]+) s \((\d+) msg/s\), cpu ([\d.]+) us/msg"
)
TAKE_LINE = re.compile(
    r"take: (\d+) messages in ([\d.]+) s \((\d+) msg/s\), received over ([\d.]+) s "
    r"\((\d+) msg/s\), cpu ([\d.]+) us/msg python, ([\d.]+) us/msg middleware"
)


@dataclass(frozen=True)
class LoadRun:
    """One run of ``vib_twin.bench.publisher publish`` into a subscriber process (the recorder or
    the bare take loop): what was sent, what arrived, and what it cost."""

    asked: float  # msg/s the publisher was paced at, 0: as fast as it can
    published: int
    publish_rate: float  # msg/s it reached
    publisher_cpu_us: float  # its CPU per message
    received: int  # messages in the bag (or taken)
    rate: float  # received / (last - first receive stamp), msg/s
    python_cpu_us: float  # the subscriber's CPU per message in its Python threads
    middleware_cpu_us: float  # ... and in the middleware's threads

    @property
    def lost(self) -> int:
        return self.published - self.received

    @property
    def kept_pace(self) -> bool:
        """Everything arrived, as fast as it was sent (no lag, no retransmission tail)."""
        return self.lost == 0 and self.rate >= 0.95 * self.publish_rate

    def describe(self) -> str:
        pace = "as fast as possible" if self.asked <= 0 else f"paced at {self.asked:.0f} msg/s"
        return (
            f"{pace}: published {self.published} at {self.publish_rate:.0f} msg/s, "
            f"{self.received} arrived ({self.lost} lost) at {self.rate:.0f} msg/s"
        )


def _load_children(work: Path) -> Children:
    """Children in a free private domain (a foreign publisher of the cab topics would
    corrupt the counts)."""
    return Children(work)


def _source_bag(work: Path) -> Path:
    source = work / "source"
    argv = [executable("vib-twin"), "simulate", "cab_seat", "--scenario", "bumps_one_side_4p4kmh"]
    argv += ["--duration", str(SOURCE_S), "--topics", *CAB_TOPICS, "--out", str(source)]
    run_once(work, "source", argv, timeout_s=300.0)
    return source


def _publish_argv(source: Path, count: int, rate: float) -> list[str]:
    return [
        sys.executable,
        "-m",
        "vib_twin.bench.publisher",
        "publish",
        str(source),
        str(count),
    ] + [
        "--rate",
        f"{rate:.0f}",
        "--topics",
        *CAB_TOPICS,
    ]


def _wait_for(child: Child, pattern: re.Pattern[str], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while pattern.search(child.stdout()) is None:
        if child.poll() is not None or time.monotonic() > deadline:
            raise BenchError(f"{child.label} never printed {pattern.pattern!r}: {child.tail()}")
        time.sleep(0.01)


def _published(child: Child, done: Finished) -> re.Match[str]:
    match = PUBLISH_LINE.search(done.stdout)
    if done.returncode != 0 or match is None:
        raise BenchError(f"publisher failed (status {done.returncode}): {child.tail()}")
    return match


def _wait_settled(bag: Path, timeout_s: float) -> None:
    """Until the bag's files stopped growing for SETTLED_S."""
    deadline = time.monotonic() + timeout_s
    size, since = -1, time.monotonic()
    while time.monotonic() - since < SETTLED_S:
        now = sum(f.stat().st_size for f in bag.glob("*.mcap"))
        if now != size:
            size, since = now, time.monotonic()
        if time.monotonic() > deadline:
            raise BenchError(f"bag {bag} still growing after {timeout_s:g} s")
        time.sleep(0.05)


def _record_run(work: Path, source: Path, count: int, rate: float) -> tuple[LoadRun, Path]:
    """``bag_recorder`` of the cab topics while the publisher sends ``count`` messages."""
    work.mkdir(parents=True)
    bag = work / "recorded"
    with _load_children(work) as children:
        recorder = children.start(
            "bag_recorder", [executable("bag_recorder"), "-o", str(bag), *CAB_TOPICS]
        )
        publisher = children.start("publisher", _publish_argv(source, count, rate))
        _wait_for(publisher, START_LINE, 120.0)
        cpu0 = thread_cpu(recorder.proc.pid)
        match = _published(publisher, publisher.wait(120.0 + count / 1000.0))
        _wait_settled(bag, 60.0)
        cpu1 = thread_cpu(recorder.proc.pid)
        recorder.stop(grace_s=20.0)
        if recorder.result is None or recorder.result.returncode != 0:
            raise BenchError(f"bag_recorder failed: {recorder.tail()}")
    with Bag(bag) as opened:
        received = sum(n for _, n in opened.topics.values())
    if received > int(match.group(1)):
        raise BenchError(f"bag {bag}: {received} messages of {match.group(1)} published")
    first, last = _receive_span_ns(bag)
    per = 1e6 / max(received, 1)
    run = LoadRun(
        asked=rate,
        published=int(match.group(1)),
        publish_rate=float(match.group(3)),
        publisher_cpu_us=float(match.group(4)),
        received=received,
        rate=received / max((last - first) * 1e-9, 1e-9),
        python_cpu_us=(cpu1[0] - cpu0[0]) * per,
        middleware_cpu_us=(cpu1[1] - cpu0[1]) * per,
    )
    return run, bag


def _take_run(work: Path, source: Path, count: int, rate: float) -> LoadRun:
    """The bare take loop (``vib_twin.bench.publisher take``) under the publisher, paced at ``rate``
    msg/s (0: as fast as it can publish)."""
    work.mkdir(parents=True)
    with Bag(source) as opened:
        specs = [f"{topic}:{msgtype}" for topic, (msgtype, _) in opened.topics.items()]
    argv = [sys.executable, "-m", "vib_twin.bench.publisher", "take", str(count), *specs]
    with _load_children(work) as children:
        taker = children.start("take", argv)
        publisher = children.start("publisher", _publish_argv(source, count, rate))
        match = _published(publisher, publisher.wait(180.0 + count / 1000.0))
        # all acknowledged: what is not queued for the loop by now was lost; let it drain
        # (~0.1 s) and stop it, rather than wait for its idle timeout
        time.sleep(SETTLED_S)
        taker.stop(grace_s=20.0)
        took = taker.result
    if took is None:
        raise BenchError(f"take loop did not stop: {taker.tail()}")
    taken = TAKE_LINE.search(took.stdout)
    if taken is None:
        raise BenchError(f"take loop printed no result (status {took.returncode}): {took.stderr}")
    return LoadRun(
        asked=rate,
        published=int(match.group(1)),
        publish_rate=float(match.group(3)),
        publisher_cpu_us=float(match.group(4)),
        received=int(taken.group(1)),
        rate=float(taken.group(5)),  # first to last receive stamp, as the recorder's
        python_cpu_us=float(taken.group(6)),
        middleware_cpu_us=float(taken.group(7)),
    )


def ladders(
    runners: tuple[Callable[[float], LoadRun], Callable[[float], LoadRun]], most: int
) -> tuple[list[LoadRun], list[LoadRun]]:
    """Both subscribers from as fast as the publisher can, down, alternated (so a spell of
    load elsewhere on the machine falls on both alike): a run that lost messages or fell
    behind the publishing is repeated paced at ``RATE_STEP`` of the rate it published at,
    ``most`` runs each at most."""
    runs: tuple[list[LoadRun], list[LoadRun]] = ([], [])
    rates = [0.0, 0.0]
    for _ in range(most):
        for i, run_at in enumerate(runners):
            if runs[i] and runs[i][-1].kept_pace:
                continue
            run = run_at(rates[i])
            runs[i].append(run)
            rates[i] = RATE_STEP * run.publish_rate
    return runs


def zero_loss(runs: list[LoadRun]) -> LoadRun | None:
    """The fastest run that lost nothing (its receive rate is the zero-loss rate)."""
    lossless = [r for r in runs if r.lost == 0]
    return max(lossless, key=lambda r: r.rate) if lossless else None


def recorder_figure(sizes: Sizes, work: Path) -> Figure:
    """The recorder's zero-loss rate against the bare rclpy take loop's, same publisher.

    A publisher process sends pre-serialized cab messages (raw publish, no model), as fast
    as it can, to the bare take loop (the recorder's subscriptions and pass, nothing
    written: what an rclpy recorder can at best take on this machine beside this
    publisher) and, in turn, to ``bag_recorder``; each goes down its ladder of offered
    rates (:func:`ladders`, the two alternated). A zero-loss rate is the receive rate
    (messages over first to last receive stamp) of the fastest run that lost nothing. The
    value is the recorder's, the baseline the take loop's; beside them, the CPU per message
    of each part and of a bare BagWriter loop over the recorded messages.
    """
    count = max(int(sizes.recorder_duration_s * RECORDER_MESSAGES_PER_S), 1000)
    source = _source_bag(work)
    take_dirs = (work / f"take_{i}" for i in range(sizes.recorder_ladder_runs))
    bags: dict[int, Path] = {}

    def take_at(rate: float) -> LoadRun:
        return _take_run(next(take_dirs), source, count, rate)

    def record_at(rate: float) -> LoadRun:
        index = len(bags)
        run, bags[index] = _record_run(work / f"record_{index}", source, count, rate)
        return run

    takes, records = ladders((take_at, record_at), sizes.recorder_ladder_runs)
    take_best = zero_loss(takes)
    best = zero_loss(records)
    kept = records.index(best) if best is not None else len(records) - 1
    for index, bag in bags.items():
        if index != kept:
            shutil.rmtree(bag)
    final = records[kept]
    messages = _raw_messages(bags[kept])
    cpu = time.thread_time()
    bare_write_rate(messages, work / "bare_write")
    write_us = (time.thread_time() - cpu) * 1e6 / max(len(messages), 1)
    del messages
    value = best.rate if best is not None else 0.0
    baseline = take_best.rate if take_best is not None else math.nan
    note = (
        f"vib_twin.bench.publisher (raw publish of pre-serialized cab_seat messages, 5 topics, "
        f"reliable, depth {QUEUE_DEPTH}), {count} messages a run. Bare rclpy take loop: "
        + "; ".join(r.describe() for r in takes)
        + ("" if take_best is not None else "; no run was loss-free, no baseline")
        + ". bag_recorder: "
        + "; ".join(r.describe() for r in records)
        + ("" if best is not None else "; value 0: no run was loss-free")
        + f". CPU per message: recorder {final.python_cpu_us:.2f} us in its Python threads "
        f"(take, hand-over, write) + {final.middleware_cpu_us:.2f} us in the middleware's "
        f"(Fast DDS receive), publisher {final.publisher_cpu_us:.2f} us; take loop "
        + (
            f"{take_best.python_cpu_us:.2f} + {take_best.middleware_cpu_us:.2f} us, publisher "
            f"{take_best.publisher_cpu_us:.2f} us"
            if take_best is not None
            else "-"
        )
        + f"; a bare BagWriter loop over the recorded messages {write_us:.2f} us"
    )
    return figure(
        "recorder_vs_bare_take_loop",
        value,
        "msg/s",
        RECORDER_TARGET,
        Check.RATIO_AT_LEAST,
        baseline=baseline,
        baseline_label="bare rclpy take loop (the recorder's pass, no writing), same publisher",
        note=note,
    )


def _lockstep_run(sizes: Sizes, work: Path) -> tuple[int, float]:
    """Steps and wall seconds of joint_rig_sim in lockstep with yaw_controller."""
    work.mkdir(parents=True)
    with Children(work) as children:
        children.start("yaw_controller", [executable("yaw_controller")])
        rig = children.start(
            "joint_rig_sim",
            [
                executable("joint_rig_sim"),
                "--ros-args",
                "-p",
                f"duration:={sizes.lockstep_duration_s}",
                "-p",
                "wait_timeout:=30.0",
            ],
        )
        done = rig.wait(60.0 + 60.0 * sizes.lockstep_duration_s)
        if done.returncode != 0:
            raise BenchError(f"joint_rig_sim exited with status {done.returncode}: {rig.tail()}")
    match = LOCKSTEP_LINE.search(done.stderr + done.stdout)
    if match is None:
        raise BenchError(f"joint_rig_sim printed no 'yaw test done' line: {done.stderr[-300:]}")
    return int(match.group(1)), float(match.group(2))


def _pingpong_run(sizes: Sizes, work: Path) -> tuple[int, float]:
    """Round trips and wall seconds of the bare ping-pong."""
    work.mkdir(parents=True)
    with Children(work) as children:
        children.start("pong", [sys.executable, "-m", "vib_twin.bench.pingpong", "pong"])
        ping = children.start(
            "ping",
            [
                sys.executable,
                "-m",
                "vib_twin.bench.pingpong",
                "ping",
                str(sizes.pingpong_round_trips),
            ],
        )
        pinged = ping.wait(60.0 + sizes.pingpong_round_trips / 200.0)
        if pinged.returncode != 0:
            raise BenchError(f"ping-pong failed (status {pinged.returncode}): {ping.tail()}")
    match = PINGPONG_LINE.search(pinged.stdout + pinged.stderr)
    if match is None:
        raise BenchError(f"ping printed no result: {pinged.stdout[-300:]}")
    return int(match.group(1)), float(match.group(2))


def lockstep_figure(sizes: Sizes, work: Path) -> Figure:
    """Steps per second of the rig and its controller in lockstep against round trips per
    second of the bare ping-pong: ``sizes.lockstep_rounds`` of each, alternated, the best of each
    (a run of a few seconds on a shared machine is easily slowed by another process;
    alternating exposes both to the same spells)."""
    locksteps: list[tuple[int, float]] = []
    pingpongs: list[tuple[int, float]] = []
    for i in range(sizes.lockstep_rounds):
        locksteps.append(_lockstep_run(sizes, work / f"lockstep_{i}"))
        pingpongs.append(_pingpong_run(sizes, work / f"pingpong_{i}"))
    steps, wall = max(locksteps, key=lambda r: r[0] / r[1])
    trips, trip_wall = max(pingpongs, key=lambda r: r[0] / r[1])
    runs = ", ".join(
        f"{s} steps in {w:.2f} s / {t} round trips in {tw:.2f} s"
        for (s, w), (t, tw) in zip(locksteps, pingpongs, strict=True)
    )
    return figure(
        "lockstep_vs_pingpong",
        steps / wall,
        "steps/s",
        0.8,
        Check.RATIO_AT_LEAST,
        baseline=trips / trip_wall,
        baseline_label="bare rclpy JointState/WrenchStamped ping-pong, SENSOR_QOS",
        note=f"joint_rig_sim + yaw_controller in lockstep ({sizes.lockstep_duration_s:g} s "
        f"of 10 kHz control) and the bare ping-pong, alternated, best of {sizes.lockstep_rounds} "
        f"each: {runs}",
    )
