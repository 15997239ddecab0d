"""The table's measured record: the stage motion drives the model (the latched
``/xy_stage/trajectory`` as the stage node plans it, else the ``/xy_stage/joint_states``
setpoints, every SETPOINT_STRIDE-th sample a knot of the cubic-Hermite rule through its
position and velocity, RK4's steps split there: every sample a knot is the same fit to 1e-11
at twice the time; one in 10 moves the fitted factors by 1e-6 (stiffness) and 7e-5
(damping) of the planned trajectory's fit, 0.05 of their standard deviation on a 4 s move);
the moving masses are the scenario's (``--set scenario=``: a bag does not carry them). The
prediction is what the table IMU measures: the specific force in the table frame and the
body rates (``table_columns`` of the twin: the same formulas), all six channels.

Time 0 of the trajectory is the first table IMU sample, as the simulator stamps them; the
model starts in static equilibrium with the stage where the motion starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vib_twin.bag.errors import BagError
from vib_twin.calibration.records import require_topics, uniform_step
from vib_twin.config import ParameterValue
from vib_twin.excitation.stage import StageTrajectory
from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.isolation_table import IsolationTableModel, MovingMass
from vib_twin.systems.isolation_table import (
    STAGE_JOINT_TOPIC,
    TABLE_IMU_TOPIC,
    TRAJECTORY_TOPIC,
    parameters_from,
    rpy_matrices,
    scenario_from,
    trajectory_from_message,
)

if TYPE_CHECKING:
    from vib_twin.bag.reader import Bag

SETPOINT_STRIDE = 10  # setpoint samples per Hermite knot of the stage motion

CHANNELS = tuple(
    f"{TABLE_IMU_TOPIC} {field}.{axis}"
    for field in ("linear_acceleration", "angular_velocity")
    for axis in "xyz"
)


@dataclass(frozen=True)
class TableRecord:
    trajectory: StageTrajectory
    masses: tuple[MovingMass, ...]
    dt: float
    measured: np.ndarray  # (N, 6) the CHANNELS
    breaks: np.ndarray | None  # where the stage acceleration jumps (RK4 splits its steps)
    channels: tuple[str, ...] = CHANNELS

    def predict(self, values: Mapping[str, ParameterValue]) -> np.ndarray:
        trajectory = self.trajectory
        model = IsolationTableModel(parameters_from(values, self.masses), trajectory.joint_names)
        steps = self.measured.shape[0] - 1
        x, v, a = model.simulation(trajectory.evaluate, self.dt, steps, self.breaks).run()
        gravity = a[:, :3] + np.array([0.0, 0.0, STANDARD_GRAVITY])
        rotation_t = rpy_matrices(x[:, 3:]).transpose(0, 2, 1)
        specific_force = np.matmul(rotation_t, gravity[:, :, None])[:, :, 0]
        return np.column_stack([specific_force, v[:, 3:]])


def read_table_record(bag: Bag, values: Mapping[str, ParameterValue]) -> TableRecord:
    """The record of a bag; BagError for a missing topic, a non-uniform IMU (the reader
    refuses non-finite samples)."""
    stage = TRAJECTORY_TOPIC if bag.topics.get(TRAJECTORY_TOPIC, ("", 0))[1] else STAGE_JOINT_TOPIC
    require_topics(
        bag,
        {
            TABLE_IMU_TOPIC: "sensor_msgs/Imu: output",
            stage: f"the stage motion, {TRAJECTORY_TOPIC} (trajectory_msgs/JointTrajectory) "
            f"or {STAGE_JOINT_TOPIC} (sensor_msgs/JointState setpoints): input",
        },
        "isolation_table",
    )
    imu = bag.imu(TABLE_IMU_TOPIC, ("angular_velocity", "linear_acceleration"))
    dt = uniform_step(imu.stamp_ns, TABLE_IMU_TOPIC, bag)
    t0 = int(imu.stamp_ns[0])
    if stage == TRAJECTORY_TOPIC:
        message = next(m for _, m in bag.messages(TRAJECTORY_TOPIC))
        trajectory = trajectory_from_message(message)
        breaks: np.ndarray | None = trajectory.time
    else:
        series = bag.joint_states(STAGE_JOINT_TOPIC)
        if series.velocity.shape != series.position.shape:
            raise BagError(
                f"bag {bag.path}: {STAGE_JOINT_TOPIC} has no velocities; the stage's motion "
                "needs positions and velocities"
            )
        n = series.stamp_ns.size
        knots = np.unique(np.r_[0:n:SETPOINT_STRIDE, n - 1])  # the last sample too
        trajectory = StageTrajectory(
            series.names,
            np.asarray((series.stamp_ns[knots] - t0) * 1e-9, dtype=np.float64),
            series.position[knots],
            series.velocity[knots],
            np.zeros_like(series.position[knots]),
        )
        breaks = trajectory.time
    measured = np.column_stack([imu.linear_acceleration, imu.angular_velocity])
    return TableRecord(trajectory, scenario_from(values).masses, dt, measured, breaks)
