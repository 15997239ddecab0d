"""``vib-twin identify BAG`` of a whole record, streamed: the memory of a block, not of the
record (a long bag). The bag's blocks (:meth:`Bag.row_blocks`) of the IMU topics and the
input are lined up by stamp, the input differentiated where the twin's excitation asks
(:class:`StreamGradient`: numpy's gradient, one row late), decimated zero-phase block by
block (:class:`~vib_twin.analysis.streamed_sums.BlockDecimator`) and summed
(:class:`~vib_twin.analysis.streamed_sums.StreamedSums`): the same numbers as
:func:`~vib_twin.analysis.identify_bag.read_channels` then ``identify``, to rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vib_twin.analysis.cab_seat import sample_rate
from vib_twin.analysis.identification import (
    FloatArray,
    Identification,
    IdentificationError,
    check_band,
    check_length,
    decimation_factor,
    identify_sums,
)
from vib_twin.analysis.identify_bag import Excitation, channel_labels
from vib_twin.analysis.streamed_sums import BlockDecimator, StreamedSums
from vib_twin.bag.reader import JOINT_STATE, Bag

IMU_WANTED = ("angular_velocity", "linear_acceleration")


@dataclass
class StreamGradient:
    """d/dt of columns ``cols`` of rows given block by block (the other columns passed
    through), as ``np.gradient`` of the whole: each row once its next one is known."""

    cols: NDArray[np.int64]
    _rows: FloatArray | None = None  # the last two rows held
    _t: FloatArray | None = None

    def add(
        self, x: FloatArray, t: FloatArray, last: bool = False
    ) -> tuple[FloatArray, FloatArray]:
        if self._rows is not None:
            x, t = np.vstack([self._rows, x]), np.concatenate([self._t, t])
        held = 0 if self._rows is None else self._rows.shape[0]
        if x.shape[0] < 2:
            if last and x.shape[0]:
                raise IdentificationError("an input of one sample cannot be differentiated")
            self._rows, self._t = x, t
            return x[:0], t[:0]
        out = x.copy()
        out[:, self.cols] = np.gradient(x[:, self.cols], t, axis=0)
        first = 1 if held == 2 else 0  # the first held row was given out last time
        stop = x.shape[0] if last else x.shape[0] - 1
        self._rows, self._t = x[-2:], t[-2:]
        return out[first:stop], t[first:stop]


@dataclass
class _Lined:
    """Blocks of each topic waiting for the others' rows of the same stamps."""

    topics: list[str]
    parts: dict[str, list[dict[str, NDArray[Any]]]] = field(default_factory=dict)

    def add(self, topic: str, block: dict[str, NDArray[Any]]) -> None:
        self.parts.setdefault(topic, []).append(block)

    def take(self) -> list[dict[str, NDArray[Any]]] | None:
        """One block per topic of the rows all of them hold, or None."""
        held = {t: sum(b["stamp_ns"].size for b in self.parts.get(t, [])) for t in self.topics}
        n = min(held.values())
        if n == 0:
            return None
        out = []
        for t in self.topics:
            joined = {k: np.concatenate([b[k] for b in self.parts[t]]) for k in self.parts[t][0]}
            out.append({k: v[:n] for k, v in joined.items()})
            self.parts[t] = [{k: v[n:] for k, v in joined.items()}]
        return out


def identify_streamed(
    bag: Bag,
    topics: Sequence[str],
    band: tuple[float, float],
    excitation: Excitation | None,
    seed: int = 0,
) -> Identification:
    """Modes of the IMU ``topics`` of ``bag`` (and the ``excitation``, where the bag has it)
    in ``band``, read block by block."""
    counts = {t: bag.count(t) for t in topics}
    source = None
    if excitation is not None and bag.topics.get(excitation.topic, ("", 0))[1]:
        if bag.topics[excitation.topic][0] != JOINT_STATE:
            raise IdentificationError(f"bag {bag.path}: {excitation.topic} is not {JOINT_STATE}")
        source = excitation
        counts[source.topic] = bag.count(source.topic)
    first = topics[0]
    if len(set(counts.values())) != 1:
        odd = next(t for t in counts if counts[t] != counts[first])
        raise IdentificationError(
            f"bag {bag.path}: {odd} has {counts[odd]} messages, {first} {counts[first]}; "
            "identify needs the topics sampled together"
        )
    lined = _Lined([*topics, *([source.topic] if source else [])])
    state: dict[str, Any] = {}
    for topic, block in bag.row_blocks(lined.topics, (*IMU_WANTED, "position", "velocity")):
        lined.add(topic, block)
        rows = lined.take()
        if rows is not None:
            _feed(state, bag, topics, rows, band, source, counts[first], last=False)
    _feed(state, bag, topics, None, band, source, counts[first], last=True)
    sums: StreamedSums = state["sums"]
    keep = ~sums.constant()
    names = [n for n, k in zip(state["names"], keep, strict=True) if k]
    if not names:
        raise IdentificationError(f"bag {bag.path}: every channel of {list(topics)} is constant")
    hankel, rms = sums.result(keep)
    return identify_sums(hankel, rms, state["rate"], band, names, sums.i, seed)


def _feed(
    state: dict[str, Any],
    bag: Bag,
    topics: Sequence[str],
    rows: list[dict[str, NDArray[Any]]] | None,
    band: tuple[float, float],
    source: Excitation | None,
    count: int,
    last: bool,
) -> None:
    if rows is None:
        if "sums" not in state:
            raise IdentificationError(f"bag {bag.path}: {topics[0]} has no messages")
        width = state["width"]
        x, t = np.empty((0, width)), np.empty(0)
    else:
        stamps = rows[0]["stamp_ns"]
        for topic, r in zip(topics, rows, strict=False):
            if not np.array_equal(r["stamp_ns"], stamps):
                raise IdentificationError(
                    f"bag {bag.path}: {topic} is not stamped as {topics[0]}; identify needs "
                    "synchronous IMU topics (give them one at a time with --topics)"
                )
        if source is not None and not np.array_equal(rows[-1]["stamp_ns"], stamps):
            raise IdentificationError(
                f"bag {bag.path}: {source.topic} is not stamped as {topics[0]}; identify needs "
                "the input sampled with the outputs"
            )
        if "sums" not in state:
            _start(state, bag, topics, rows, band, source, count)
        else:
            steps = np.diff(np.concatenate([[state["stamp"]], stamps]))
            dt = 1e9 / state["fs"]
            if np.max(np.abs(steps - dt)) > max(2.0, 1e-3 * dt):
                k = int(np.argmax(np.abs(steps - dt)))
                raise IdentificationError(
                    f"bag {bag.path}: {topics[0]}: non-uniform stamps (step {steps[k]} ns "
                    f"after {state['stamp']} ns, {dt:.0f} ns before); identify needs uniform "
                    "sampling"
                )
        state["stamp"] = stamps[-1]
        blocks = [
            np.hstack([r["linear_acceleration"], r["angular_velocity"]])
            for r in rows[: len(topics)]
        ]
        if source is not None:
            blocks.append(_input_rows(rows[-1], source))
        x = np.hstack(blocks)
        t = (stamps - state["t0"]) * 1e-9
    for grad in state["gradients"]:
        x, t = grad.add(x, t, last)
    d = state["decimator"].add(x, last)
    n = state["outputs"]
    state["sums"].add(d[:, :n], d[:, n:] if source is not None else None)


def _input_rows(r: dict[str, NDArray[Any]], source: Excitation) -> FloatArray:
    x = np.asarray(r["position"], dtype=float)
    v = r.get("velocity")
    if source.derivative == 2 and v is not None and v.shape == x.shape:
        return np.asarray(v, dtype=float)  # differentiated once more
    return x


def _start(
    state: dict[str, Any],
    bag: Bag,
    topics: Sequence[str],
    rows: list[dict[str, NDArray[Any]]],
    band: tuple[float, float],
    source: Excitation | None,
    count: int,
) -> None:
    stamps = rows[0]["stamp_ns"]
    fs = sample_rate(stamps, f"bag {bag.path}: {topics[0]}")
    if band[1] >= fs / 2:
        raise IdentificationError(
            f"--band {band[0]:g} {band[1]:g}: FMAX must be below the Nyquist frequency "
            f"{fs / 2:g} Hz of {topics[0]} ({fs:g} Hz)"
        )
    q = decimation_factor(fs, band[1])
    rate = fs / q
    check_band(band, rate)
    outputs = 6 * len(topics)
    names = [n for t in topics for n in channel_labels(t)]
    inputs = 0
    gradients = []
    if source is not None:
        r = rows[-1]
        inputs = r["position"].shape[1]
        v = r.get("velocity")
        times = 1 if (v is not None and v.shape == r["position"].shape) else 2
        cols = np.arange(outputs, outputs + inputs)
        gradients = [StreamGradient(cols) for _ in range(times if source.derivative else 0)]
    samples = -(-count // q)  # ceil: decimate's length
    i = check_length(samples, rate, band, outputs)
    state.update(
        fs=fs, rate=rate, t0=stamps[0], names=names, outputs=outputs, width=outputs + inputs,
        gradients=gradients, decimator=BlockDecimator(q, outputs + inputs),
        sums=StreamedSums(samples, outputs, inputs, i),
    )  # fmt: skip
