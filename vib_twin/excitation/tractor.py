"""Road to cab-mount base motion through a rigid tractor body on four tyres.

The paper measured the base motion at the mounts; to run its test road without those
records we need the tractor body between road and cab. The body is a rigid body (heave,
roll, pitch) on point-contact tyres, each a linear spring and damper; the rear wheels
follow the front ones on the same track, delayed by wheelbase / speed. The cab's reaction
on the body is neglected (one-way coupling): the cab is 325.5 kg against a body of about
1,800 kg, so the body modes shift by a few per cent at most. Every body parameter is an
assumption (the paper gives none); the defaults and their reasoning are in
``config/cab_seat.yaml`` under ``tractor``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from vib_twin.excitation.errors import ExcitationError
from vib_twin.excitation.road import RoadProfile
from vib_twin.models.linear import (
    DiscreteBaseExcitedSystem,
    FloatArray,
    discretize_base_excited,
)


@dataclass(frozen=True)
class BaseMotion:
    """Vertical displacement and velocity of each mount base, uniformly sampled."""

    time: FloatArray  # (N,) s
    displacement: FloatArray  # (N, mounts) m
    velocity: FloatArray  # (N, mounts) m/s

    @property
    def dt(self) -> float:
        return float(self.time[1] - self.time[0])


@dataclass(frozen=True)
class TractorBody:
    """Rigid tractor body on front and rear tyres (body frame as the cab's, SI units)."""

    wheelbase: float
    front_axle_x: float
    front_track: float
    rear_track: float
    body_mass: float
    body_roll_inertia: float
    body_pitch_inertia: float
    body_cg_x: float
    front_tyre_stiffness: float
    front_tyre_damping: float
    rear_tyre_stiffness: float
    rear_tyre_damping: float

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if name in ("front_axle_x", "body_cg_x"):
                continue
            if not np.isfinite(value) or value <= 0.0:
                raise ExcitationError(
                    f"tractor.{name} = {value!r} is invalid; it must be a positive number"
                )
        rear_x = self.front_axle_x - self.wheelbase
        if not rear_x < self.body_cg_x < self.front_axle_x:
            raise ExcitationError(
                f"tractor.body_cg_x = {self.body_cg_x!r} m must lie between the axles: the "
                f"rear at tractor.front_axle_x - tractor.wheelbase = {rear_x:g} m and the "
                f"front at tractor.front_axle_x = {self.front_axle_x:g} m"
            )

    def _matrices(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        # tyre contacts front-left, front-right, rear-left, rear-right: (x, y)
        xf, xr = self.front_axle_x, self.front_axle_x - self.wheelbase
        tf, tr = self.front_track / 2, self.rear_track / 2
        wheels = np.array([[xf, tf], [xf, -tf], [xr, tr], [xr, -tr]])
        # body heave/roll/pitch -> wheel-point vertical motion
        dirs = np.column_stack([np.ones(4), wheels[:, 1], -(wheels[:, 0] - self.body_cg_x)])
        k = np.array([self.front_tyre_stiffness] * 2 + [self.rear_tyre_stiffness] * 2)
        c = np.array([self.front_tyre_damping] * 2 + [self.rear_tyre_damping] * 2)
        mass = np.diag([self.body_mass, self.body_roll_inertia, self.body_pitch_inertia])
        return mass, (dirs.T * c) @ dirs, (dirs.T * k) @ dirs, dirs.T * c, dirs.T * k

    def mount_base_motion(
        self,
        left: RoadProfile,
        right: RoadProfile,
        speed: float,
        duration: float,
        dt: float,
        mount_xy: FloatArray,
    ) -> BaseMotion:
        """Base motion of mounts at ``mount_xy`` (M, 2) for the body driven over the tracks.

        The body starts at rest on the road at s = 0 (front axle); the road must be flat
        there for a quiet start, which the scenario's lead-in ensures.
        """
        if not np.isfinite(speed) or speed <= 0.0:
            raise ExcitationError(f"speed = {speed!r} m/s is invalid; it must be positive")
        if not np.isfinite(duration) or duration <= 0.0:
            raise ExcitationError(f"duration = {duration!r} s is invalid; it must be positive")
        n = int(round(duration / dt)) + 1
        time = np.arange(n, dtype=np.float64) * dt
        s_front = speed * time
        s_rear = s_front - self.wheelbase
        road = np.empty((n, 4))  # left front, right front, left rear, right rear
        road_rate = np.empty((n, 4))
        for column, (track, s) in enumerate(
            ((left, s_front), (right, s_front), (left, s_rear), (right, s_rear))
        ):
            if track is right and right is left and column % 2 == 1:
                # bumps on both sides are one profile: the right wheel sees the left's road
                road[:, column], road_rate[:, column] = (
                    road[:, column - 1],
                    road_rate[:, column - 1],
                )
            else:
                road[:, column], road_rate[:, column] = track.height(s), speed * track.slope(s)
        _, _, stiffness, _, base_k = self._matrices()
        discrete = _discrete(self, dt)
        z0 = np.linalg.solve(stiffness, base_k @ road[0])
        z, zdot, _ = discrete.response(
            discrete.initial_state(z0, np.zeros(3), road[0]), road, road_rate
        )
        mount_xy = np.asarray(mount_xy, dtype=float)
        to_mount = np.column_stack(
            [np.ones(len(mount_xy)), mount_xy[:, 1], -(mount_xy[:, 0] - self.body_cg_x)]
        )
        return BaseMotion(time=time, displacement=z @ to_mount.T, velocity=zdot @ to_mount.T)


@lru_cache(maxsize=8)
def _discrete(body: TractorBody, dt: float) -> DiscreteBaseExcitedSystem:
    """The body's exact discrete model at ``dt`` (a matrix exponential): formed once per
    body and step, since every run over a road at one rate needs the same one."""
    mass, damping, stiffness, base_c, base_k = body._matrices()
    return discretize_base_excited(mass, damping, stiffness, base_c, base_k, dt)
