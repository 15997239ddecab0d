"""The offline yaw test as a stream of segments: the durability run of any length.

:func:`vib_twin.systems.reflexion_joint.yaw_test_run` builds a message object per message,
~7x the cost of the closed loop itself. Here the same loop (the same rig object, controller
and order of float operations) keeps each segment's numbers in columns and encodes them a
topic at a time (:mod:`vib_twin.bag.encode`); everything the loop carries from one control
period to the next (the rig's integrator state, the step index, the last reference sample)
lives in :class:`YawTestLoop` across segments, so the messages do not depend on where the
run is cut (tested bit for bit against one segment, and field for field against
``yaw_test_run``). Memory: one segment, ~7 MB per simulated second (measured), whatever the
run's duration.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vib_twin.bag.cdr import row_bytes, set_stamps, wrench_stamped_layout
from vib_twin.bag.encode import encode_bytes
from vib_twin.models.linear import FloatArray
from vib_twin.models.yaw_test import YawTestController
from vib_twin.ros_interface import ClockColumns, JointStateColumns
from vib_twin.systems.reflexion_joint import (
    ACTUATOR_NAMES,
    ACTUATOR_STATE_TOPIC,
    ACTUATOR_WRENCH_TOPIC,
    CLOCK_TOPIC,
    CONSTRAINT_NAMES,
    CONSTRAINT_TOPIC,
    FRAME,
    JOINT_NAMES,
    JOINT_TOPIC,
    REFERENCE_NAMES,
    REFERENCE_TOPIC,
    ReflexionJointTwin,
    reference_values,
)
from vib_twin.systems.streamed import Segment, TopicBatch

StampArray = NDArray[np.int64]
DEFAULT_SEGMENT_S = 1.0  # simulated s per segment: ~7 MB, ~0.3 s of work on 2 cores


def wrench_rows(stamp_ns: StampArray, force_xz: FloatArray, frame_id: str) -> NDArray[np.uint8]:
    """CDR of ``wrench_message(ns, (F_X, 0, F_Z))`` for every row: (n, message size) bytes."""
    layout = wrench_stamped_layout(frame_id)
    rows = layout.empty(len(stamp_ns))  # F_Y and the torque stay the template's zeros
    set_stamps(rows, stamp_ns, ACTUATOR_WRENCH_TOPIC)
    rows["force"][:, 0] = force_xz[:, 0]
    rows["force"][:, 2] = force_xz[:, 1]
    return row_bytes(rows)


@dataclass(frozen=True)
class YawColumns:
    """Consecutive control periods of the closed loop, stamped ``stamp_ns``, as columns."""

    stamp_ns: StampArray  # every control period
    measured: FloatArray  # (n, 4): X_E, Z_E, X_E', Z_E' (m, m/s)
    command: FloatArray  # (n, 2): F_X, F_Z (N)
    reference_ns: StampArray
    reference: FloatArray  # (m, 6): yaw, X_E, Z_E desired, then their rates
    output_ns: StampArray
    position: FloatArray  # (p, 7) the joint coordinates, held ones exactly zero
    velocity: FloatArray  # (p, 7)
    constraint: FloatArray  # (p, 4) ball_y, ball_z (N), pitch, roll (N m)

    def segment(self) -> Segment:
        """The messages, in the live run's topic order, as CDR rows."""
        fast, slow, out = self.stamp_ns, self.reference_ns, self.output_ns
        empty = np.zeros((len(out), 0))
        columns: list[tuple[str, NDArray[np.uint8]]] = [
            (CLOCK_TOPIC, encode_bytes(ClockColumns(fast), CLOCK_TOPIC)),
            (
                ACTUATOR_STATE_TOPIC,
                encode_bytes(
                    JointStateColumns(
                        fast,
                        ACTUATOR_NAMES,
                        self.measured[:, :2],
                        self.measured[:, 2:],
                        frame_id=FRAME,
                    ),
                    ACTUATOR_STATE_TOPIC,
                ),
            ),
            (ACTUATOR_WRENCH_TOPIC, wrench_rows(fast, self.command, FRAME)),
            (
                REFERENCE_TOPIC,
                encode_bytes(
                    JointStateColumns(
                        slow, REFERENCE_NAMES, self.reference[:, :3], self.reference[:, 3:]
                    ),
                    REFERENCE_TOPIC,
                ),
            ),
            (
                JOINT_TOPIC,
                encode_bytes(
                    JointStateColumns(out, JOINT_NAMES, self.position, self.velocity),
                    JOINT_TOPIC,
                ),
            ),
            (
                CONSTRAINT_TOPIC,
                encode_bytes(
                    JointStateColumns(out, CONSTRAINT_NAMES, empty, empty, self.constraint),
                    CONSTRAINT_TOPIC,
                ),
            ),
        ]
        stamps = {CLOCK_TOPIC: fast, ACTUATOR_STATE_TOPIC: fast, ACTUATOR_WRENCH_TOPIC: fast}
        stamps |= {REFERENCE_TOPIC: slow, JOINT_TOPIC: out, CONSTRAINT_TOPIC: out}
        batches = tuple(TopicBatch(topic, stamps[topic], raw) for topic, raw in columns)
        return Segment(batches, len(fast))


class YawTestLoop:
    """``yaw_test_run``'s closed loop, run a segment at a time: at control period k the
    state is measured, the PD command computed from it at t_k, the reference sampled when a
    new reference period begins, the joint coordinates and constraint forces output every
    ``joint_decimation`` periods, and the rig integrated to t_k+1 holding the command."""

    def __init__(
        self, twin: ReflexionJointTwin, controller: YawTestController, reference_rate: float
    ) -> None:
        self.twin = twin
        self.controller = controller
        self.rig = twin.rig()
        self.reference_ns = round(1e9 / reference_rate)
        self.last_reference = -1
        self.step = 0  # the next control period

    @property
    def done(self) -> bool:
        return self.step > self.twin.steps

    def run(self, stop: int) -> YawColumns:
        """Control periods ``step`` .. ``stop - 1`` (at most to the end of the run)."""
        twin, rig, command = self.twin, self.rig, self.controller.command
        first, stop = self.step, min(stop, twin.steps + 1)
        control_ns, last_step, every = twin.control_ns, twin.steps, twin.joint_decimation
        reference_ns, last_reference = self.reference_ns, self.last_reference
        measured_rows: list[tuple[float, float, float, float]] = []
        commands: list[tuple[float, float]] = []
        reference_stamps: list[int] = []
        references: list[tuple[float, ...]] = []
        output_stamps: list[int] = []
        positions: list[tuple[float, ...]] = []
        velocities: list[tuple[float, ...]] = []
        constraints: list[tuple[float, float, float, float]] = []
        for k in range(first, stop):
            ns = k * control_ns
            measured = rig.actuator_state()
            fx, fz = command(ns * 1e-9, measured)
            measured_rows.append(measured)
            commands.append((fx, fz))
            if ns // reference_ns != last_reference:
                last_reference = ns // reference_ns
                reference_stamps.append(ns)
                references.append(reference_values(ns, self.controller))
            if k % every == 0:
                out = rig.outputs(fx, fz)
                output_stamps.append(ns)
                positions.append(out.position)
                velocities.append(out.velocity)
                constraints.append(out.constraint)
            if k < last_step:
                rig.advance(fx, fz)
        self.step, self.last_reference = stop, last_reference
        return YawColumns(
            np.arange(first, stop, dtype=np.int64) * control_ns,
            _table(measured_rows, 4),
            _table(commands, 2),
            np.array(reference_stamps, dtype=np.int64),
            _table(references, 6),
            np.array(output_stamps, dtype=np.int64),
            _table(positions, 7),
            _table(velocities, 7),
            _table(constraints, 4),
        )


def _table(rows: Sequence[tuple[float, ...]], width: int) -> FloatArray:
    table: FloatArray = np.array(rows, dtype=np.float64).reshape(len(rows), width)
    return table


def yaw_test_segments(loop: YawTestLoop, segment_steps: int) -> Iterator[Segment]:
    """The whole run, ``segment_steps`` control periods per segment."""
    while not loop.done:
        yield loop.run(loop.step + segment_steps).segment()
