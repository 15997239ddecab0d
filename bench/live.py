"""Figures over DDS: the recorder against a bare rosbags write loop, the rig/controller
lockstep against a bare ping-pong. Each run in its own private ROS domain."""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from mcap.reader import make_reader

from bench.figures import Check, Figure, figure
from bench.procs import BenchError, Children, executable
from bench.sizes import Sizes
from vib_twin.bag.reader import topics as bag_topics
from vib_twin.bag.writer import BagWriter

CAB_TOPICS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"]
LOCKSTEP_LINE = re.compile(r"yaw test done: (\d+) steps in ([\d.]+) s \((\d+) steps/s\)")
PINGPONG_LINE = re.compile(r"pingpong: (\d+) round trips in ([\d.]+) s")
SAMPLES_LINE = re.compile(r"scenario done: (\d+) samples")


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


def recorder_figure(sizes: Sizes, work: Path) -> Figure:
    bag = work / "recorded"
    with Children(work) as children:
        recorder = children.start(
            "bag_recorder", [executable("bag_recorder"), "-o", str(bag), *CAB_TOPICS]
        )
        sim = children.start(
            "cab_seat_sim",
            [
                executable("cab_seat_sim"),
                "--ros-args",
                "-p",
                "real_time_factor:=0.0",
                "-p",
                "wait_for_subscribers:=1",
                "-p",
                f"duration:={sizes.recorder_duration_s}",
                "-p",
                "wait_timeout:=30.0",
            ],
        )
        done = sim.wait(60.0 + 20.0 * sizes.recorder_duration_s)
        if done.returncode != 0:
            raise BenchError(f"cab_seat_sim exited with status {done.returncode}: {sim.tail()}")
        recorder.stop(grace_s=10.0)
        if recorder.result is None or recorder.result.returncode != 0:
            raise BenchError(f"bag_recorder failed: {recorder.tail()}")
    match = SAMPLES_LINE.search(done.stderr + done.stdout)
    if match is None:
        raise BenchError(f"cab_seat_sim did not report its sample count: {done.stderr[-300:]}")
    published = int(match.group(1)) * len(CAB_TOPICS)
    recorded = sum(count for _, count in bag_topics(bag).values())
    first, last = _receive_span_ns(bag)
    rate = recorded / max((last - first) * 1e-9, 1e-9)
    lost = published - recorded
    messages = _raw_messages(bag)
    baseline = bare_write_rate(messages, work / "bare_write")
    result = figure(
        "recorder_vs_rosbags_write",
        rate if lost == 0 else 0.0,
        "msg/s",
        0.8,
        Check.RATIO_AT_LEAST,
        baseline=baseline,
        baseline_label="BagWriter loop over the same serialized messages",
        note=f"cab_seat_sim real_time_factor 0 -> bag_recorder, {sizes.recorder_duration_s:g} "
        f"s of data: {recorded}/{published} messages recorded ({lost} lost) at "
        f"{rate:.0f} msg/s (first to last receive stamp)"
        + ("" if lost == 0 else "; value 0: not loss-free"),
    )
    return result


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
