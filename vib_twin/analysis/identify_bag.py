"""A bag's channels for :mod:`vib_twin.analysis.identification`, and ``vib-twin identify``'s run.

Here the IMU topics are read one at a time and decimated at once (zero-phase, over the whole
topic: a split bag gives the same samples as its unsplit original), so what is held is one
topic at the recorded rate and the decimated record: ``--window`` and tests. A whole record
is streamed instead (:mod:`vib_twin.analysis.identify_stream`, the memory of a block).
Channels are named "TOPIC AXIS" (:func:`channel_labels`):
linear acceleration ``x y z``, angular velocity ``gyro x``, ``gyro y``, ``gyro z``; a channel
that is constant (an axis the motion does not reach, noise-free) is left out. The input, where
the twin records its excitation (:data:`EXCITATIONS`): the cab's /cab/mounts base
displacements; the table's stage setpoints (/xy_stage/joint_states) as accelerations, the
moving masses' inertial forces m q'' (their positions are ramps of up to 1.4 m whose
standardisation the drift dominates: 3x the scatter of the table's modes in the B7 check).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vib_twin.analysis.cab_seat import sample_rate
from vib_twin.analysis.identification import (
    FloatArray,
    Identification,
    IdentificationError,
    decimate,
    decimation_factor,
    identify,
    identify_window,
    windows,
)
from vib_twin.bag.reader import IMU, JOINT_STATE, Bag


@dataclass(frozen=True)
class Excitation:
    """Where a twin records its excitation (a JointState topic) and what of it is the input."""

    topic: str
    derivative: int  # 0: the joints' positions; 2: their accelerations


EXCITATIONS = {
    "cab_seat": Excitation("/cab/mounts", 0),
    "isolation_table": Excitation("/xy_stage/joint_states", 2),
}
INPUT_TOPICS = {name: e.topic for name, e in EXCITATIONS.items()}
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Channels:
    y: FloatArray  # (N, l) decimated
    names: list[str]
    u: FloatArray | None  # (N, m) decimated, or None: output-only
    rate_hz: float  # decimated
    recorded_hz: float


def channel_labels(topic: str) -> list[str]:
    """An IMU topic's channels in the order identify stacks them: acceleration, then rate."""
    return [f"{topic} {a}" for a in AXES] + [f"{topic} gyro {a}" for a in AXES]


def imu_topics(bag: Bag, topics: Sequence[str] | None) -> list[str]:
    held = bag.topics
    if topics:
        for t in topics:
            if t not in held:
                raise IdentificationError(
                    f"--topics {t}: bag {bag.path} has no such topic; it has {sorted(held)}"
                )
            if held[t][0] != IMU:
                raise IdentificationError(
                    f"--topics {t} is {held[t][0]}; identify reads {IMU} topics"
                )
        return list(topics)
    found = sorted(t for t, (kind, n) in held.items() if kind == IMU and n)
    if not found:
        raise IdentificationError(f"bag {bag.path} has no {IMU} topic to identify modes from")
    return found


def varying(block: FloatArray) -> NDArray[np.bool_]:
    """The channels (columns) of an IMU's samples that are not constant."""
    spread = block.std(axis=0)
    return np.asarray(spread > 1e-9 * max(1.0, float(np.abs(block).max(initial=0.0))))


def read_channels(
    bag: Bag,
    topics: Sequence[str],
    band: tuple[float, float],
    excitation: Excitation | None,
    decimated: bool = True,
) -> Channels:
    """The IMU channels (and the input) of ``bag``, decimated for ``band`` (or, not
    ``decimated``, at the recorded rate: windows are decimated one by one)."""
    ys: list[FloatArray] = []
    names: list[str] = []
    stamps0 = None
    q = 1
    fs = 0.0
    for topic in topics:
        series = bag.imu(topic, ("angular_velocity", "linear_acceleration"))
        if stamps0 is None:
            stamps0 = series.stamp_ns
            fs = sample_rate(stamps0, f"bag {bag.path}: {topic}")
            if band[1] >= fs / 2:
                raise IdentificationError(
                    f"--band {band[0]:g} {band[1]:g}: FMAX must be below the Nyquist frequency "
                    f"{fs / 2:g} Hz of {topic} ({fs:g} Hz)"
                )
            q = decimation_factor(fs, band[1]) if decimated else 1
        elif not np.array_equal(series.stamp_ns, stamps0):
            raise IdentificationError(
                f"bag {bag.path}: {topic} is not stamped as {topics[0]}; identify needs "
                "synchronous IMU topics (give them one at a time with --topics)"
            )
        block = np.hstack([series.linear_acceleration, series.angular_velocity])
        labels = channel_labels(topic)
        keep = varying(block)
        ys.append(decimate(block[:, keep], q))
        names += [n for n, k in zip(labels, keep, strict=True) if k]
    u = None
    if excitation is not None and bag.topics.get(excitation.topic, ("", 0))[1]:
        u = decimate(_input(bag, excitation, stamps0, topics[0]), q)
    if not names:
        raise IdentificationError(f"bag {bag.path}: every channel of {list(topics)} is constant")
    return Channels(np.hstack(ys), names, u, fs / q, fs)


def _input(
    bag: Bag, excitation: Excitation, stamps: NDArray[np.int64] | None, first: str
) -> FloatArray:
    """The excitation's samples at the recorded rate: positions, or their second derivative
    (central differences; of the recorded velocities where the topic has them)."""
    topic = excitation.topic
    if bag.topics[topic][0] != JOINT_STATE:
        raise IdentificationError(f"bag {bag.path}: {topic} is not {JOINT_STATE}")
    joints = bag.joint_states(topic)
    if stamps is None or not np.array_equal(joints.stamp_ns, stamps):
        raise IdentificationError(
            f"bag {bag.path}: {topic} is not stamped as {first}; identify needs the input "
            "sampled with the outputs"
        )
    x = np.asarray(joints.position, dtype=float)
    if excitation.derivative == 0:
        return x
    t = (joints.stamp_ns - joints.stamp_ns[0]) * 1e-9
    v = np.asarray(joints.velocity, dtype=float)
    if v.shape != x.shape:  # positions alone: differentiate twice
        v = np.gradient(x, t, axis=0)
    return np.asarray(np.gradient(v, t, axis=0))


def default_band(frequencies_hz: Sequence[float]) -> tuple[float, float]:
    """From the twin's modes: 0.7 x the lowest to 1.3 x the highest."""
    return 0.7 * min(frequencies_hz), 1.3 * max(frequencies_hz)


def identify_channels(
    ch: Channels, band: tuple[float, float], window: tuple[float, float] | None
) -> Identification | list[Identification]:
    if window is None:
        return identify(ch.y, ch.rate_hz, band, ch.names, ch.u)
    spans = windows(ch.y.shape[0], ch.rate_hz, *window)  # ch at the recorded rate
    return [
        identify_window(ch.y[w], ch.rate_hz, band, ch.names, None if ch.u is None else ch.u[w])
        for w in spans
    ]


def summary(result: Identification) -> str:
    lines = [f"{result.method}; {result.rate_hz:g} Hz, {result.block_rows} block rows"]
    lines.append("  f (Hz)   sigma f    zeta    sigma zeta  largest components")
    for m in result.modes:
        top = sorted(m.shape.items(), key=lambda kv: -abs(kv[1]))[:3]
        shape = ", ".join(f"{k} {v:+.2f}" for k, v in top)
        lines.append(
            f"{m.frequency_hz:9.3f} {m.frequency_std_hz:9.4f} {m.damping_ratio:8.4f} "
            f"{m.damping_std:10.5f}  {shape}"
        )
    if not result.modes:
        lines.append(f"  no stable mode in {result.band[0]:g}-{result.band[1]:g} Hz")
    return "\n".join(lines)
