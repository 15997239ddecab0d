"""The cab's measured record: the base motion at the mounts (``/cab/mounts``, as the
simulator records it: positions q and velocities q' of every mount) drives the model; its
prediction is what the IMUs measure of it, the seat's and the cab's vertical specific force
and the cab's roll and pitch rates (``sample_columns`` of the twin: the same functions).

The model starts where the simulator starts it, in static equilibrium over q[0] at rest; a
field record that starts moving differs from it by a transient (the roll mode's decays in
~1 / (zeta omega) = 0.4 s).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vib_twin.bag.errors import BagError
from vib_twin.calibration.records import on_stamps, require_topics, uniform_step
from vib_twin.config import ParameterValue
from vib_twin.models.cab_seat import (
    CabSeatModel,
    body_angular_velocity,
    imu_specific_force,
)
from vib_twin.systems.cab_seat import (
    CAB_IMU_TOPIC,
    MOUNT_TOPIC,
    SEAT_IMU_TOPIC,
    mounts_from,
    parameters_from,
)

if TYPE_CHECKING:
    from vib_twin.bag.reader import Bag

CHANNELS = (
    f"{SEAT_IMU_TOPIC} linear_acceleration.z",
    f"{CAB_IMU_TOPIC} linear_acceleration.z",
    f"{CAB_IMU_TOPIC} angular_velocity.x",
    f"{CAB_IMU_TOPIC} angular_velocity.y",
)
NEEDED = {
    MOUNT_TOPIC: "the mounts' base motion, sensor_msgs/JointState: input",
    SEAT_IMU_TOPIC: "sensor_msgs/Imu: output",
    CAB_IMU_TOPIC: "sensor_msgs/Imu: output",
}


@dataclass(frozen=True)
class CabRecord:
    time: np.ndarray  # (N,) s from the first sample
    q: np.ndarray  # (N, mounts) m
    qdot: np.ndarray  # (N, mounts) m/s
    measured: np.ndarray  # (N, 4) the CHANNELS
    channels: tuple[str, ...] = CHANNELS

    def predict(self, values: Mapping[str, ParameterValue]) -> np.ndarray:
        response = CabSeatModel(parameters_from(values)).simulate(self.time, self.q, self.qdot)
        z, zdot, zddot = response.position, response.velocity, response.acceleration
        roll, pitch = z[:, 1], z[:, 2]
        gyro = body_angular_velocity(roll, zdot[:, 2], zdot[:, 1])
        seat = imu_specific_force(zddot[:, 3], roll, pitch)[:, 2]
        cab = imu_specific_force(zddot[:, 0], roll, pitch)[:, 2]
        return np.column_stack([seat, cab, gyro[:, 0], gyro[:, 1]])


def read_cab_record(bag: Bag, values: Mapping[str, ParameterValue]) -> CabRecord:
    """The record of a bag; BagError for a missing topic, other mounts than the model's, a
    non-uniform input, outputs that do not span it (the reader refuses non-finite samples)."""
    require_topics(bag, NEEDED, "cab_seat")
    n_mounts = len(mounts_from(values))
    mounts = bag.joint_states(MOUNT_TOPIC)
    expected = tuple(f"mount_{i + 1}" for i in range(n_mounts))
    if mounts.names != expected:
        raise BagError(
            f"bag {bag.path}: {MOUNT_TOPIC} names {list(mounts.names)}; the model's mounts "
            f"are {list(expected)} (its mount_x / mount_y)"
        )
    if mounts.velocity.shape != mounts.position.shape:
        raise BagError(f"bag {bag.path}: {MOUNT_TOPIC} has no velocities; the fit needs q and q'")
    dt = uniform_step(mounts.stamp_ns, MOUNT_TOPIC, bag)
    imus = bag.imus([SEAT_IMU_TOPIC, CAB_IMU_TOPIC], ("angular_velocity", "linear_acceleration"))
    seat, cab = imus[SEAT_IMU_TOPIC], imus[CAB_IMU_TOPIC]
    at = mounts.stamp_ns
    seat_z = on_stamps(seat.stamp_ns, seat.linear_acceleration[:, 2:], at, SEAT_IMU_TOPIC, bag)
    cab_rows = np.column_stack([cab.linear_acceleration[:, 2], cab.angular_velocity[:, :2]])
    cab_on = on_stamps(cab.stamp_ns, cab_rows, at, CAB_IMU_TOPIC, bag)
    time = np.arange(at.size) * dt
    return CabRecord(time, mounts.position, mounts.velocity, np.column_stack([seat_z, cab_on]))
