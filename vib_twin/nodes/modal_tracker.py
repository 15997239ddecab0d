"""``modal_tracker``: modes of live or replayed IMU topics over a sliding window, on /diagnostics.

Subscribes to the ``sensor_msgs/Imu`` topics in ``topics`` (and, for input-output
identification, the measured excitation ``input_topic``, a ``sensor_msgs/JointState`` such as
the cab's ``/cab/mounts``), buffers the samples by their stamps and every ``step_s`` of stamps
identifies the modes of the last ``window_s`` within ``band`` with the code and on the windows
of ``vib-twin identify --window --step`` (covariance SSI, block-bootstrap sigma). Each window
is published as a ``diagnostic_msgs/DiagnosticArray`` stamped with its last sample: a status
for the window, then one per mode (frequency, damping, their sigma, and against the
``reference`` modes file, as ``identify --json`` writes it, their deviations in Hz and in
sigma: OK within ``n_warn`` sigma, WARN, ERROR beyond ``n_error``; a reference mode not
identified is WARN). A malformed or non-finite message is ignored with a throttled warning.

Messages are taken from the subscription handles (:class:`vib_twin.nodes.take.Inbox`) and a
sample counts once every topic has its stamp; a stamp one topic never delivers (it sent a
later one, or went quiet) is dropped and the window holding it reports the gap. Each window
is identified in a worker thread (numpy's LAPACK calls release the GIL), so intake goes on;
if identification falls more than MAX_PENDING windows behind, the oldest waiting window is
skipped and counted (``skipped_windows``), never a message.
"""

from __future__ import annotations

import bisect
import heapq
import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu, JointState

from vib_twin.analysis.cab_seat import sample_rate
from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.identification import Identification, IdentificationError, identify_window
from vib_twin.analysis.identify_bag import AXES, varying
from vib_twin.analysis.modal_status import (
    DEFAULT_N_ERROR,
    DEFAULT_N_WARN,
    ModeStatus,
    mode_statuses,
    read_reference,
)
from vib_twin.analysis.monitor import Level
from vib_twin.calibration.measured_modes import MeasuredMode
from vib_twin.config import ParameterKind, ParameterSpec, Schema, as_float
from vib_twin.errors import ConfigError, VibTwinError
from vib_twin.nodes.common import LiveNode, StopFlag, log, run_node, serve, wait_for_subscribers
from vib_twin.nodes.node_help import NodeInterface, NodeTopic
from vib_twin.nodes.take import Inbox
from vib_twin.ros_interface import INPUT_QOS, checked_acceleration, stamp, stamp_ns

DIAGNOSTICS_TOPIC = "/diagnostics"
DIAGNOSTICS_QOS = QoSProfile(depth=10)  # rclpy's default profile, as vibration_monitor's
RATE_SAMPLES = 16  # complete samples before the rate is taken (sample_rate's minimum)
PATIENCE_S = 1.0  # a stream quiet this long (wall) no longer holds back the others' samples
MAX_PENDING = 4  # windows queued for identification; beyond, the oldest waiting is skipped

SCHEMA = Schema(
    [
        ParameterSpec(
            "topics",
            ParameterKind.STRING_ARRAY,
            ["/cab/imu", "/seat/imu"],
            description="Imu topics stamped alike (identify's channel order: as listed)",
        ),
        ParameterSpec(
            "input_topic",
            ParameterKind.STRING,
            "none",
            description="JointState of the measured excitation, e.g. /cab/mounts "
            "('none': output-only)",
        ),
        ParameterSpec(
            "window_s",
            ParameterKind.FLOAT,
            30.0,
            "s",
            "each identification's record (identify --window)",
            minimum=0.1,
            maximum=3600.0,
        ),
        ParameterSpec(
            "step_s",
            ParameterKind.FLOAT,
            10.0,
            "s",
            "a window every step of stamps (identify --step)",
            minimum=1e-3,
            maximum=3600.0,
        ),
        ParameterSpec(
            "band",
            ParameterKind.FLOAT_ARRAY,
            [3.0, 46.0],
            "Hz",
            "FMIN FMAX of the modes sought (default: the cab's)",
            minimum=0.0,
            maximum=1e5,
            exclusive_minimum=True,
            length=2,
        ),
        ParameterSpec(
            "reference",
            ParameterKind.STRING,
            "none",
            description="modes file (identify --json, with sigma) the modes are judged "
            "against ('none': none)",
        ),
        ParameterSpec(
            "wait_for_subscribers",
            ParameterKind.INT,
            0,
            description="subscribe only once /diagnostics has this many subscribers",
            minimum=0,
            maximum=1000,
        ),
        ParameterSpec("wait_timeout", ParameterKind.FLOAT, 10.0, "s", minimum=1e-3, maximum=3600.0),
        ParameterSpec(
            "n_warn",
            ParameterKind.FLOAT,
            DEFAULT_N_WARN,
            "sigma",
            "a deviation beyond this many sigma is WARN (2: outside the 95 % interval)",
            minimum=0.1,
            maximum=100.0,
        ),
        ParameterSpec(
            "n_error",
            ParameterKind.FLOAT,
            DEFAULT_N_ERROR,
            "sigma",
            "beyond this many sigma ERROR (>= n_warn)",
            minimum=0.1,
            maximum=100.0,
        ),
    ]
)

INTERFACE = NodeInterface(
    executable="modal_tracker",
    summary=__doc__,
    schema=SCHEMA,
    publishes=[
        NodeTopic(
            DIAGNOSTICS_TOPIC,
            "diagnostic_msgs/msg/DiagnosticArray",
            DIAGNOSTICS_QOS,
            "per window: its status, then one per mode",
        )
    ],
    subscribes=[
        NodeTopic("each topic of topics", "sensor_msgs/msg/Imu", INPUT_QOS, "the outputs"),
        NodeTopic(
            "input_topic",
            "sensor_msgs/msg/JointState",
            INPUT_QOS,
            "the measured excitation (positions), if given",
        ),
    ],
)


@dataclass(frozen=True)
class Window:
    number: int  # from 0, as identify --window's list
    stamps: np.ndarray  # (n,) int64 ns
    y: np.ndarray  # (n, 6 per topic) at the recorded rate
    u: np.ndarray | None


@dataclass(frozen=True)
class WindowResult:
    window: Window
    identification: Identification | None
    error: str  # why no identification ("" when there is one)


def track(window: Window, channels: list[str], band: tuple[float, float]) -> WindowResult:
    """Identify one window (run in the worker thread): identify's per-window path."""
    try:
        fs = sample_rate(window.stamps, "window")
        topics = window.y.shape[1] // 6  # each topic's constant axes left out, as identify
        keep = np.concatenate([varying(window.y[:, 6 * j : 6 * j + 6]) for j in range(topics)])
        if not keep.any():
            raise IdentificationError("every channel is constant")
        names = [c for c, k in zip(channels, keep, strict=True) if k]
        result = identify_window(window.y[:, keep], fs, band, names, window.u)
    except (IdentificationError, AnalysisError, ValueError, np.linalg.LinAlgError) as exc:
        # (a window of data no identification fits, e.g. an SVD that does not converge on
        # a degenerate record: that window's status says so, the node goes on)
        return WindowResult(window, None, str(exc))
    return WindowResult(window, result, "")


class ModalTrackerNode(LiveNode):
    def __init__(self) -> None:
        super().__init__("modal_tracker", SCHEMA)
        topics = [str(t) for t in self._list("topics")]
        if len(set(topics)) != len(topics):
            raise ConfigError(f"topics: a topic is given twice in {topics}")
        band = [float(b) for b in self._list("band")]
        if not band[0] < band[1]:
            raise ConfigError(f"band = {band}: valid FMIN < FMAX (Hz)")
        self.band = (band[0], band[1])
        n_warn, n_error = as_float(self.values, "n_warn"), as_float(self.values, "n_error")
        if n_warn > n_error:
            raise ConfigError(
                f"n_warn = {n_warn:g} > n_error = {n_error:g}: valid n_warn <= n_error"
            )
        self.n_warn, self.n_error = n_warn, n_error
        ref = str(self.values["reference"])
        self.reference: list[MeasuredMode] | None = None
        if ref != "none":
            self.reference = read_reference(Path(ref), "reference")
        self.input_topic = str(self.values["input_topic"])
        self.topics = topics
        self.channels = [
            name
            for t in topics
            for name in [f"{t} {a}" for a in AXES] + [f"{t} gyro {a}" for a in AXES]
        ]
        self.streams = len(topics) + (self.input_topic != "none")
        self.inbox = Inbox(self)
        self.publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        # the stamps of ``pending`` as a heap (each stream in order; streams interleave)
        # stamp -> (wall time first seen, stream -> row)
        self.pending: dict[int, tuple[float, dict[int, tuple[float, ...]]]] = {}
        self.latest = [-1] * self.streams  # per stream: its newest stamp and when (wall)
        self.last_wall = [0.0] * self.streams
        self.order: list[int] = []
        self.last_done = -1  # the newest stamp appended (older sets come too late)
        self.stamps: list[int] = []
        self.rows: list[tuple[float, ...]] = []
        self.inputs: list[tuple[float, ...]] = []
        self.dt_ns = 0.0  # median step of the first complete samples
        self.start_ns = 0
        self.window_n = self.step_n = 0
        self.next_window = 0
        self.rejected = self.dropped = self.skipped = 0
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="identify")
        self.queue: list[Future[WindowResult]] = []

    def _list(self, key: str) -> list[Any]:
        value = self.values[key]
        assert isinstance(value, list)
        return value

    # ------------------------------------------------------------------ intake

    def stream_name(self, stream: int) -> str:
        return self.topics[stream] if stream < len(self.topics) else self.input_topic

    def on_message(self, stream: int, msg: Any) -> None:
        name = self.stream_name(stream)
        try:
            ns = stamp_ns(msg.header.stamp)
            if stream < len(self.topics):
                a, w = msg.linear_acceleration, msg.angular_velocity
                acc = checked_acceleration((float(a.x), float(a.y), float(a.z)))
                row = acc + (float(w.x), float(w.y), float(w.z))
            else:
                row = tuple(float(v) for v in msg.position)
            if not row or not all(math.isfinite(v) for v in row):
                raise ValueError(f"non-finite or empty values {row!r}")
            if ns <= self.last_done:
                raise ValueError(f"stamp {ns} ns is not after the last sample taken")
        except (ValueError, TypeError, AttributeError) as exc:
            self.rejected += 1
            log(self).warning(f"{name}: message ignored: {exc}", throttle_duration_sec=1.0)
            return
        self.latest[stream] = max(self.latest[stream], ns)
        self.last_wall[stream] = time.monotonic()
        if ns not in self.pending:
            self.pending[ns] = (time.monotonic(), {})
            heapq.heappush(self.order, ns)
        self.pending[ns][1].setdefault(stream, row)

    def complete(self, now: float) -> None:
        """Append every complete sample set in stamp order. The oldest incomplete one waits
        for its missing streams, and is dropped (the window holding it has a gap) once each
        has sent a later stamp (each stream comes in order: that sample is lost) or, the set
        waiting PATIENCE_S, has sent nothing for as long (a stream that stopped or never
        started). Each check follows a take of every queue, so a node that lags (its queues
        full, the identification busy) drops nothing."""
        while self.order:
            ns = self.order[0]
            first_seen, row = self.pending[ns]
            if len(row) < self.streams:
                missing = [s for s in range(self.streams) if s not in row]
                waited = now - first_seen > PATIENCE_S
                if not all(
                    self.latest[s] > ns or (waited and now - self.last_wall[s] > PATIENCE_S)
                    for s in missing
                ):
                    return
                self.dropped += 1
                absent = ", ".join(self.stream_name(s) for s in missing)
                log(self).warning(
                    f"sample at {ns} ns never came on {absent}; dropped",
                    throttle_duration_sec=1.0,
                )
            else:
                self.append(ns, row)
            del self.pending[heapq.heappop(self.order)]

    def append(self, ns: int, row: dict[int, tuple[float, ...]]) -> None:
        if self.inputs and len(row[len(self.topics)]) != len(self.inputs[0]):
            self.rejected += 1
            log(self).warning(
                f"{self.input_topic}: {len(row[len(self.topics)])} positions at {ns} ns, not "
                f"{len(self.inputs[0])} as before; sample ignored",
                throttle_duration_sec=1.0,
            )
            return
        self.last_done = ns
        self.stamps.append(ns)
        self.rows.append(sum((row[i] for i in range(len(self.topics))), ()))
        if self.streams > len(self.topics):
            self.inputs.append(row[len(self.topics)])
        if self.window_n == 0 and len(self.stamps) >= RATE_SAMPLES:
            self.start_timing()
        self.cut_windows()

    def start_timing(self) -> None:
        """The windows as identify --window --step cuts them: n = round(window_s fs),
        step = round(step_s fs), from the first sample; fs as identify takes it."""
        try:
            fs = sample_rate(np.array(self.stamps), self.topics[0])
        except AnalysisError as exc:
            raise VibTwinError(f"modal_tracker: the first samples: {exc}") from None
        if self.band[1] >= fs / 2:
            raise VibTwinError(
                f"band = [{self.band[0]:g}, {self.band[1]:g}]: FMAX must be below the "
                f"Nyquist frequency {fs / 2:g} Hz of {self.topics[0]} ({fs:g} Hz)"
            )
        self.dt_ns = 1e9 / fs
        self.window_n = int(round(as_float(self.values, "window_s") * fs))
        self.step_n = int(round(as_float(self.values, "step_s") * fs))
        if self.step_n < 1:
            raise VibTwinError(f"step_s = {self.values['step_s']}: below one sample (1/{fs:g} s)")
        self.start_ns = self.stamps[0]
        log(self).info(
            f"{fs:g} Hz: windows of {self.window_n} samples every {self.step_n}, "
            f"band {self.band[0]:g}-{self.band[1]:g} Hz"
        )

    def bound(self, k: int) -> int:
        """Stamp (ns) from which sample k of the stream counts (half a step before it)."""
        return self.start_ns + round((k - 0.5) * self.dt_ns)

    def cut_windows(self) -> None:
        while self.window_n and self.stamps[-1] >= self.bound(
            self.next_window * self.step_n + self.window_n - 1
        ):
            first = self.next_window * self.step_n
            a = bisect.bisect_left(self.stamps, self.bound(first))
            b = bisect.bisect_left(self.stamps, self.bound(first + self.window_n))
            u = np.array(self.inputs[a:b]) if self.inputs else None
            window = Window(
                self.next_window, np.array(self.stamps[a:b]), np.array(self.rows[a:b]), u
            )
            self.submit(window)
            self.next_window += 1
            keep = bisect.bisect_left(self.stamps, self.bound(self.next_window * self.step_n))
            del self.stamps[:keep], self.rows[:keep], self.inputs[:keep]

    def submit(self, window: Window) -> None:
        waiting = [f for f in self.queue if not f.running() and not f.done()]
        if len(waiting) >= MAX_PENDING and waiting[0].cancel():
            self.queue.remove(waiting[0])
            self.skipped += 1
            log(self).warning(
                "identification slower than step_s: a window skipped", throttle_duration_sec=1.0
            )
        self.queue.append(self.worker.submit(track, window, self.channels, self.band))

    # ------------------------------------------------------------------ output

    def publish_done(self) -> None:
        while self.queue and self.queue[0].done():
            self.publish(self.queue.pop(0).result())

    def publish(self, result: WindowResult) -> None:
        w = result.window
        values: dict[str, float | str] = {
            "window": float(w.number),
            "window_start_s": float(w.stamps[0]) * 1e-9,
            "window_end_s": float(w.stamps[-1]) * 1e-9,
            "samples": float(w.stamps.size),
            "rejected_messages": float(self.rejected),
            "dropped_samples": float(self.dropped),
            "skipped_windows": float(self.skipped),
        }
        statuses: list[ModeStatus] = []
        if result.identification is None:
            level, message = Level.ERROR, f"not identified: {result.error}"
        else:
            ident = result.identification
            values |= {
                "method": ident.method,
                "rate_hz": ident.rate_hz,
                "modes": float(len(ident.modes)),
            }
            statuses = mode_statuses(ident.modes, self.reference, self.n_warn, self.n_error)
            level = max((s.level for s in statuses), default=Level.OK)
            counts = {lv: sum(s.level == lv for s in statuses) for lv in (Level.WARN, Level.ERROR)}
            message = (
                f"{len(ident.modes)} modes in {self.band[0]:g}-{self.band[1]:g} Hz; "
                f"{counts[Level.WARN]} WARN, {counts[Level.ERROR]} ERROR"
            )
        hardware = ",".join(self.topics)
        msg = DiagnosticArray()
        msg.header.stamp = stamp(int(w.stamps[-1]))  # the record's time, not the wall's
        msg.status = [_status("modal_tracker: window", level, message, hardware, values)] + [
            _status(s.name, s.level, s.message, hardware, s.values) for s in statuses
        ]
        self.publisher.publish(msg)
        log(self).info(f"window {w.number} ({values['window_start_s']:.3f} s): {message}")

    def listen(self) -> None:
        """Subscribe to the streams (after /diagnostics has its subscribers, if asked: a
        player waiting for our subscriptions then knows a recorder of ours listens too)."""
        for i, t in enumerate(self.topics):
            self.inbox.add(self.create_subscription(Imu, t, partial(self.on_message, i), INPUT_QOS))
        if self.input_topic != "none":
            index = len(self.topics)
            self.inbox.add(
                self.create_subscription(
                    JointState, self.input_topic, partial(self.on_message, index), INPUT_QOS
                )
            )

    def run(self, executor: Any, stop: StopFlag) -> int:
        wait_for_subscribers(
            self,
            [DIAGNOSTICS_TOPIC],
            int(as_float(self.values, "wait_for_subscribers")),
            as_float(self.values, "wait_timeout"),
            executor,
            stop,
        )
        self.listen()
        topics = self.topics + ([self.input_topic] if self.input_topic != "none" else [])
        log(self).info(f"tracking modes of {', '.join(topics)}")

        def step(now: float) -> bool:
            self.complete(now)
            self.publish_done()
            return False

        try:
            serve(self.inbox, self.on_message, executor, stop, step)
        finally:
            self.worker.shutdown(wait=False, cancel_futures=True)
        return 0


def _status(
    name: str, level: Level, message: str, hardware: str, values: dict[str, float | str]
) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=bytes([int(level)]),
        name=name,
        message=message,
        hardware_id=hardware,
        # a number's exact text (repr round-trips): a reader gets the computed float
        values=[
            KeyValue(key=k, value=v if isinstance(v, str) else repr(float(v)))
            for k, v in values.items()
        ],
    )


def main(args: list[str] | None = None) -> None:
    run_node(INTERFACE, lambda _: ModalTrackerNode(), args)


if __name__ == "__main__":
    main()
