"""Tractor cab on suspension mounts with a suspended seat (seed 000, eqs. 1-6 and appendix).

Coordinates (REP-103 body axes, x forward, y left, z up, as in the paper):
``cab_z`` heave of the cab centre of gravity (m), ``cab_roll`` phi about x (rad),
``cab_pitch`` theta about y (rad), ``seat_z`` absolute heave of the seat (m).

A point (x, y) of the cab moves vertically by ``z_c + (y - y_c) phi - (x - x_c) theta``
(paper eq. 5; right-handed rotations, a positive pitch lowers the front). Each mount i is a
spring k_i and damper c_i between the cab point and its base displacement q_i; the seat
suspension (k_s, c_s) joins the seat mass to the cab point under the seat. The paper writes
the matrices for four equal mounts (appendix); here they are assembled mount by mount, so
any number of mounts, each with its own position and properties, gives the same result
when the paper's case is entered (checked in the tests against the appendix formulas).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.errors import ModelError
from vib_twin.models.linear import (
    DiscreteBaseExcitedSystem,
    FloatArray,
    discretize_base_excited,
    frequency_response,
)
from vib_twin.models.modes import Mode, modal_analysis

DOF_NAMES = ("cab_z", "cab_roll", "cab_pitch", "seat_z")
# the parameters that give each DOF its stiffness (a modal analysis names them if it has none)
STIFFNESS_OF = {
    "cab_z": "mount_stiffness",
    "cab_roll": "mount_stiffness and the mounts' spread in mount_y",
    "cab_pitch": "mount_stiffness and the mounts' spread in mount_x",
    "seat_z": "seat_stiffness",
}


@dataclass(frozen=True)
class Mount:
    """One cab suspension mount: position in the body frame (m), stiffness, damping."""

    x: float
    y: float
    stiffness: float
    damping: float


@dataclass(frozen=True)
class CabSeatParameters:
    """Physical parameters of the cab-seat system, SI units."""

    cab_mass: float
    cab_roll_inertia: float
    cab_pitch_inertia: float
    cab_cg_x: float
    cab_cg_y: float
    seat_mass: float
    seat_x: float
    seat_y: float
    seat_stiffness: float
    seat_damping: float
    mounts: tuple[Mount, ...]
    operator_mass: float = 0.0

    def __post_init__(self) -> None:
        positive = {
            "cab_mass": self.cab_mass,
            "cab_roll_inertia": self.cab_roll_inertia,
            "cab_pitch_inertia": self.cab_pitch_inertia,
            "seat_mass": self.seat_mass,
            "seat_stiffness": self.seat_stiffness,
        }
        for name, value in positive.items():
            if not np.isfinite(value) or value <= 0.0:
                raise ModelError(f"{name} = {value!r} is invalid; it must be a positive number")
        non_negative = {"seat_damping": self.seat_damping, "operator_mass": self.operator_mass}
        for name, value in non_negative.items():
            if not np.isfinite(value) or value < 0.0:
                raise ModelError(f"{name} = {value!r} is invalid; it must be >= 0")
        if len(self.mounts) < 3:
            raise ModelError(
                f"mounts: {len(self.mounts)} given; at least 3 non-collinear mounts are needed "
                "to carry heave, roll and pitch"
            )
        for i, m in enumerate(self.mounts, start=1):
            if not np.isfinite(m.stiffness) or m.stiffness <= 0.0:
                raise ModelError(
                    f"mount_stiffness of mount {i} = {m.stiffness!r} N/m is invalid; "
                    "it must be positive"
                )
            if not np.isfinite(m.damping) or m.damping < 0.0:
                raise ModelError(
                    f"mount_damping of mount {i} = {m.damping!r} N*s/m is invalid; it must be >= 0"
                )
        xy = np.array([[m.x - self.cab_cg_x, m.y - self.cab_cg_y] for m in self.mounts])
        spread = np.linalg.svd(xy - xy.mean(axis=0), compute_uv=False)
        if spread[-1] < 1e-6 * max(spread[0], 1e-12):
            raise ModelError(
                "mount_x/mount_y: the mounts are collinear; the cab would have no roll or "
                f"pitch stiffness (positions {xy.tolist()} m relative to the cab CG)"
            )

    @property
    def seated_mass(self) -> float:
        """Mass carried by the seat suspension: seat plus operator (kg)."""
        return self.seat_mass + self.operator_mass


def _point_vector(x: float, y: float, cg_x: float, cg_y: float) -> FloatArray:
    """Vertical motion of cab point (x, y) per unit of (z_c, phi, theta): eq. 5."""
    return np.array([1.0, y - cg_y, -(x - cg_x)])


@dataclass(frozen=True)
class CabSeatResponse:
    """Time histories of a simulation, one row per sample."""

    time: FloatArray
    position: FloatArray  # (N, 4) DOF_NAMES order: m, rad, rad, m
    velocity: FloatArray
    acceleration: FloatArray


@dataclass(frozen=True)
class FrequencyResponse:
    """Acceleration FRFs from each mount's base displacement, complex, shape (F, mounts).

    ``acceleration[dof]`` is (m/s^2)/m or (rad/s^2)/m; the accelerance is -omega^2 times
    the receptance, so the seat entry is the seat's vertical transmissibility times
    -omega^2.
    """

    frequency_hz: FloatArray
    acceleration: dict[str, NDArray[np.complex128]] = field(default_factory=dict)


class CabSeatModel:
    """The 4-DOF cab-seat model: matrices, modes, FRFs and exact time simulation."""

    dof_names = DOF_NAMES

    def __init__(self, parameters: CabSeatParameters) -> None:
        self.parameters = parameters
        p = parameters
        mounts = [_point_vector(m.x, m.y, p.cab_cg_x, p.cab_cg_y) for m in p.mounts]
        seat_point = _point_vector(p.seat_x, p.seat_y, p.cab_cg_x, p.cab_cg_y)
        n_mounts = len(p.mounts)
        # Generalised "direction" of each spring: the spring stretches by d . [z, q].
        mount_dirs = np.zeros((n_mounts, 4))
        mount_dirs[:, :3] = np.array(mounts)
        seat_dir = np.concatenate([-seat_point, [1.0]])
        k = np.array([m.stiffness for m in p.mounts])
        c = np.array([m.damping for m in p.mounts])
        self.mass_matrix = np.diag(
            [p.cab_mass, p.cab_roll_inertia, p.cab_pitch_inertia, p.seated_mass]
        )
        self.stiffness_matrix = (mount_dirs.T * k) @ mount_dirs + p.seat_stiffness * np.outer(
            seat_dir, seat_dir
        )
        self.damping_matrix = (mount_dirs.T * c) @ mount_dirs + p.seat_damping * np.outer(
            seat_dir, seat_dir
        )
        # Generalised forces per unit base displacement / velocity of each mount.
        self.base_stiffness = mount_dirs.T * k
        self.base_damping = mount_dirs.T * c
        self._equations = (  # M, C, K, C_b, K_b of M z'' + C z' + K z = C_b q' + K_b q
            self.mass_matrix,
            self.damping_matrix,
            self.stiffness_matrix,
            self.base_damping,
            self.base_stiffness,
        )
        self._discrete: dict[float, DiscreteBaseExcitedSystem] = {}

    @property
    def n_mounts(self) -> int:
        return len(self.parameters.mounts)

    def modes(self) -> list[Mode]:
        """Natural frequencies (undamped and damped), damping ratios and mode shapes."""
        return modal_analysis(
            self.mass_matrix,
            self.damping_matrix,
            self.stiffness_matrix,
            self.dof_names,
            STIFFNESS_OF,
        )

    def frf(self, frequency_hz: FloatArray) -> FrequencyResponse:
        """Acceleration response of every DOF to unit base displacement of each mount."""
        f = np.asarray(frequency_hz, dtype=float)
        receptance = frequency_response(*self._equations, f)
        omega2 = (2 * np.pi * f) ** 2
        acc = -omega2[:, None, None] * receptance
        return FrequencyResponse(
            frequency_hz=f,
            acceleration={name: acc[:, i, :] for i, name in enumerate(self.dof_names)},
        )

    def discretize(self, dt: float) -> DiscreteBaseExcitedSystem:
        """Exact (matrix exponential, first-order hold) discrete model at step ``dt``.

        Formed once per step size: the live node, the offline run and a sweep's repeated
        runs of one model share it.
        """
        discrete = self._discrete.get(dt)
        if discrete is None:
            discrete = discretize_base_excited(*self._equations, dt)
            self._discrete[dt] = discrete
        return discrete

    def static_state(self, q0: FloatArray) -> FloatArray:
        """Coordinates in static equilibrium over base displacement ``q0`` (relative to the
        unloaded position: the gravity sag is a constant offset we leave out, as the paper).
        """
        z: FloatArray = np.linalg.solve(self.stiffness_matrix, self.base_stiffness @ q0)
        return z

    def stepper(self, dt: float, q0: FloatArray) -> CabSeatStepper:
        """A sample-by-sample simulator (used by the live node)."""
        return CabSeatStepper(self, self.discretize(dt), np.asarray(q0, dtype=float))

    def simulate(self, time: FloatArray, q: FloatArray, qdot: FloatArray) -> CabSeatResponse:
        """Exact response to base motion sampled at uniform ``time`` (N,), ``q``/``qdot``
        (N, mounts), starting from static equilibrium over ``q[0]`` at rest.

        The whole history at once (:meth:`DiscreteBaseExcitedSystem.response`); the live node's
        :class:`CabSeatStepper` advances the same discrete model a sample at a time, and the
        two agree to rounding (the bound there, tested).
        """
        time = np.asarray(time, dtype=float)
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.n_mounts or q.shape != qdot.shape:
            raise ModelError(
                f"base motion has shape q{q.shape}, qdot{qdot.shape}; expected (N, "
                f"{self.n_mounts}) for both, one column per mount"
            )
        if time.size != q.shape[0] or time.size < 2:
            raise ModelError(
                f"time has {time.size} samples for {q.shape[0]} base-motion rows; "
                "they must match and be at least 2"
            )
        discrete = self.discretize(float(time[1] - time[0]))
        q0 = q[0]
        x0 = discrete.initial_state(self.static_state(q0), np.zeros(4), q0)
        z, zdot, zddot = discrete.response(x0, q, qdot)
        return CabSeatResponse(time=time, position=z, velocity=zdot, acceleration=zddot)


class CabSeatStepper:
    """Advances the exact discrete model one sample at a time."""

    def __init__(
        self, model: CabSeatModel, discrete: DiscreteBaseExcitedSystem, q0: FloatArray
    ) -> None:
        self.model = model
        self.discrete = discrete
        self._q = q0
        z0 = model.static_state(q0)
        self.state = discrete.initial_state(z0, np.zeros(4), q0)

    def advance(self, q_next: FloatArray) -> FloatArray:
        """Move to the next sample under a linear base ramp; returns the new state."""
        self.state = self.discrete.step(self.state, self._q, q_next)
        self._q = q_next
        return self.state

    def outputs(self, q: FloatArray, qdot: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Coordinates, velocities, accelerations at the current sample."""
        return self.discrete.outputs(self.state, q, qdot)


def imu_specific_force(
    vertical_acceleration: FloatArray, roll: FloatArray, pitch: FloatArray
) -> FloatArray:
    """Accelerometer reading (REP-145: specific force incl. gravity) in a frame rolled and
    pitched with the cab, for a point accelerating vertically; shape (..., 3).

    World specific force is (0, 0, a + g); the sensor sees R^T of it with R = Ry(pitch) Rx(roll)
    (yaw is not a DOF of the model).
    """
    f = np.asarray(vertical_acceleration) + STANDARD_GRAVITY
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    return np.stack([-sp * f, sr * cp * f, cr * cp * f], axis=-1)


def body_angular_velocity(
    roll: FloatArray, pitch_rate: FloatArray, roll_rate: FloatArray
) -> FloatArray:
    """Gyroscope reading in the cab frame for roll/pitch Euler rates (yaw rate zero)."""
    sr, cr = np.sin(roll), np.cos(roll)
    return np.stack([roll_rate, cr * pitch_rate, -sr * pitch_rate], axis=-1)


def orientation_quaternion(roll: FloatArray, pitch: FloatArray) -> FloatArray:
    """Quaternion (x, y, z, w) of R = Ry(pitch) Rx(roll), yaw zero."""
    hr, hp = np.asarray(roll) / 2, np.asarray(pitch) / 2
    cr, sr, cp, sp = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp)
    return np.stack([sr * cp, cr * sp, -sr * sp, cr * cp], axis=-1)
