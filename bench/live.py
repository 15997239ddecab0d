"""Figures over DDS: the recorder against a bare rosbags write loop, the rig/controller
lockstep against a bare ping-pong. Each run in its own private ROS domain."""

from __future__ import annotations

import os
import re
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from bench.figures import Check, Figure, figure
from bench.procs import BenchError, Child, Children, Finished, executable, run_once
from bench.publisher import thread_cpu
from bench.sizes import Sizes
from vib_twin.bag.reader import topics as bag_topics
from vib_twin.bag.writer import BagWriter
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
PREFILL_PER_TOPIC = 4000  # a pre-filled take: below the 5000 samples a Fast DDS reader holds
RATE_STEP = 0.8  # a run that lost messages is repeated at this fraction of what it recorded
RECORDER_RUNS = 3  # at most: as fast as possible, then two steps down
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
    """One run of ``bench.publisher publish`` into a subscriber process (the recorder or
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
    return [sys.executable, "-m", "bench.publisher", "publish", str(source), str(count)] + [
        "--rate",
        f"{rate:.0f}",
        "--topics",
        *CAB_TOPICS,
    ]


def _wait_for(child: Child, pattern: re.Pattern[str], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while pattern.search(child.stdout()) is None:
        if child.proc.poll() is not None or time.monotonic() > deadline:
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
    received = sum(n for _, n in bag_topics(bag).values())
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


def _take_run(work: Path, source: Path, count: int, prefill: bool) -> LoadRun:
    """The bare take loop (``bench.publisher take``) under the publisher, as fast as it can
    publish; with ``prefill`` the loop starts once everything is queued for it."""
    work.mkdir(parents=True)
    go = work / "go"
    specs = [f"{topic}:{msgtype}" for topic, (msgtype, _) in bag_topics(source).items()]
    argv = [sys.executable, "-m", "bench.publisher", "take", str(count), *specs]
    with _load_children(work) as children:
        taker = children.start("take", argv + (["--start-file", str(go)] if prefill else []))
        publisher = children.start("publisher", _publish_argv(source, count, 0.0))
        match = _published(publisher, publisher.wait(180.0 + count / 1000.0))
        go.touch()
        took = taker.wait(60.0)
    taken = TAKE_LINE.search(took.stdout)
    if taken is None:
        raise BenchError(f"take loop printed no result (status {took.returncode}): {took.stderr}")
    return LoadRun(
        asked=0.0,
        published=int(match.group(1)),
        publish_rate=float(match.group(3)),
        publisher_cpu_us=float(match.group(4)),
        received=int(taken.group(1)),
        # pre-filled, the loop's own rate (first to last take); live, the receive rate
        rate=float(taken.group(3) if prefill else taken.group(5)),
        python_cpu_us=float(taken.group(6)),
        middleware_cpu_us=float(taken.group(7)),
    )


def recorder_figure(sizes: Sizes, work: Path) -> Figure:
    """The recorder's sustained zero-loss rate against a bare BagWriter loop.

    A publisher process sends pre-serialized cab messages (raw publish, no model) to
    ``bag_recorder`` as fast as it can; a run that lost messages or whose arrival fell
    behind the publishing is repeated paced at ``RATE_STEP`` of the rate the previous one
    published. The value is the rate (messages over first to last receive stamp) of the
    fastest loss-free run, 0 if none was; the baseline is the BagWriter loop over that
    run's messages. Beside it: the bare rclpy take loop
    (the recorder's pass with nothing written), with its queues pre-filled (the ceiling
    of any rclpy recorder) and live under the same publisher, and the CPU per message of
    each part, which says where the limit is.
    """
    count = max(int(sizes.recorder_duration_s * RECORDER_MESSAGES_PER_S), 1000)
    source = _source_bag(work)
    prefilled = _take_run(
        work / "take_prefilled", source, min(count, PREFILL_PER_TOPIC * len(CAB_TOPICS)), True
    )
    live_take = _take_run(work / "take_live", source, count, False)
    runs: list[tuple[LoadRun, Path]] = []
    rate = 0.0
    for attempt in range(RECORDER_RUNS):
        run, bag = _record_run(work / f"record_{attempt}", source, count, rate)
        runs.append((run, bag))
        if run.kept_pace:
            break
        rate = RATE_STEP * run.publish_rate
    lossless = [r for r in runs if r[0].lost == 0]
    final, bag = max(lossless, key=lambda r: r[0].rate) if lossless else runs[-1]
    for _, other in runs:
        if other != bag:
            shutil.rmtree(other)
    messages = _raw_messages(bag)
    cpu = time.thread_time()
    baseline = bare_write_rate(messages, work / "bare_write")
    write_us = (time.thread_time() - cpu) * 1e6 / max(len(messages), 1)
    del messages
    value = final.rate if final.lost == 0 else 0.0
    note = (
        f"bench.publisher (raw publish of pre-serialized cab_seat messages, 5 topics, reliable, "
        f"depth {QUEUE_DEPTH}) -> bag_recorder, {count} messages a run: "
        + "; ".join(r.describe() for r, _ in runs)
        + ("" if final.lost == 0 else "; value 0: no run was loss-free")
        + (f"; value: the run at {final.rate:.0f} msg/s" if len(runs) > 1 and value else "")
        + f". CPU per message: recorder {final.python_cpu_us:.2f} us in its Python threads "
        f"(take, hand-over, write) + {final.middleware_cpu_us:.2f} us in the middleware's "
        f"(Fast DDS receive), publisher {final.publisher_cpu_us:.2f} us, the BagWriter loop "
        f"{write_us:.2f} us. Bare rclpy take loop (the recorder's pass, nothing written): "
        f"from pre-filled queues {prefilled.python_cpu_us:.2f} us a message "
        f"({prefilled.rate:.0f} msg/s wall over {prefilled.received}): the ceiling of any "
        f"rclpy recorder, {write_us / max(prefilled.python_cpu_us, 1e-9):.2f} x the write "
        f"loop per CPU second; live, {live_take.describe()}, "
        f"{live_take.python_cpu_us:.2f} + {live_take.middleware_cpu_us:.2f} us. "
        + _recorder_verdict([r for r, _ in runs], final, value, baseline, write_us)
    )
    return figure(
        "recorder_vs_rosbags_write",
        value,
        "msg/s",
        0.8,
        Check.RATIO_AT_LEAST,
        baseline=baseline,
        baseline_label="BagWriter loop over the same serialized messages",
        note=note,
    )


def _recorder_verdict(
    runs: list[LoadRun], final: LoadRun, value: float, baseline: float, write_us: float
) -> str:
    """Why the ratio is what it is, from the measured costs."""
    if value >= 0.8 * baseline:
        return "Target met."
    flood = runs[0]
    cost = final.publisher_cpu_us + final.python_cpu_us + final.middleware_cpu_us
    if final is flood and flood.kept_pace:
        where = (
            f"publisher-bound: the recorder took everything the publisher could send; a "
            f"message costs {cost:.1f} us of CPU end to end on {os.cpu_count()} shared cores"
        )
    elif final.lost == 0:
        what = (
            f"{flood.lost} of {flood.published} were lost (a queue overran)"
            if flood.lost
            else f"arrival stretched to {flood.rate:.0f} msg/s (the middleware resends, late, "
            "what its shared-memory queue dropped)"
        )
        where = (
            f"at the publisher's full {flood.publish_rate:.0f} msg/s {what}; a message costs "
            f"{cost:.1f} us of CPU end to end on {os.cpu_count()} shared cores"
        )
    else:
        where = "every run lost messages"
    ratio = write_us / max(final.python_cpu_us, 1e-9)
    return (
        f"Below 0.8: {where}. The recorder's Python threads (the part the GIL serialises) "
        f"cost {final.python_cpu_us:.2f} us a message against the write loop's "
        f"{write_us:.2f} us: by that part alone it could sustain {ratio:.2f} x the write "
        f"loop, if the publisher and the middleware's threads had cores of their own."
    )


def lockstep_figure(sizes: Sizes, work: Path) -> Figure:
    with Children(work) as children:
        controller = children.start("yaw_controller", [executable("yaw_controller")])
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
        del controller
    match = LOCKSTEP_LINE.search(done.stderr + done.stdout)
    if match is None:
        raise BenchError(f"joint_rig_sim printed no 'yaw test done' line: {done.stderr[-300:]}")
    steps, wall = int(match.group(1)), float(match.group(2))
    ours = steps / wall
    with Children(work) as children:
        children.start("pong", [sys.executable, "-m", "bench.pingpong", "pong"])
        ping = children.start(
            "ping",
            [sys.executable, "-m", "bench.pingpong", "ping", str(sizes.pingpong_round_trips)],
        )
        pinged = ping.wait(60.0 + sizes.pingpong_round_trips / 200.0)
        if pinged.returncode != 0:
            raise BenchError(f"ping-pong failed (status {pinged.returncode}): {ping.tail()}")
    pong_match = PINGPONG_LINE.search(pinged.stdout + pinged.stderr)
    if pong_match is None:
        raise BenchError(f"ping printed no result: {pinged.stdout[-300:]}")
    trips, trip_wall = int(pong_match.group(1)), float(pong_match.group(2))
    return figure(
        "lockstep_vs_pingpong",
        ours,
        "steps/s",
        0.8,
        Check.RATIO_AT_LEAST,
        baseline=trips / trip_wall,
        baseline_label="bare rclpy JointState/WrenchStamped ping-pong, SENSOR_QOS",
        note=f"joint_rig_sim + yaw_controller: {steps} steps in {wall:.2f} s "
        f"({sizes.lockstep_duration_s:g} s of 10 kHz control); ping-pong {trips} round "
        f"trips in {trip_wall:.2f} s",
    )
