"""The durability rig's yaw test (seed 002 §5): reference motion and the PD position law.

The rig holds Y = Z = theta = psi = 0 (eq. 6) and drives point E of the joint with two
actuator forces F_X, F_Z so that the joint yaws as phi_d = (pi/18) sin(pi t) (eq. 2), the
other free coordinates staying at their targets X_d = X-bar (the computed equilibrium) and
x_Gd = 221 mm (eq. 4). With theta = 0, eq. 3 puts E at
    X_E = X + (x_G + e) cos(phi),   Z_E = Z - (x_G + e) sin(phi),
so the desired path is the arc of eq. 5: X_E1 = X-bar + (x_Gd + e) cos(phi_d),
Z_E1 = -(x_Gd + e) sin(phi_d). The actuators follow eq. 7, a PD law on E's X and Z.

Why the control period matters (issue 4, and ``sampled_pd_spectral_radius``): the gains
k_P = 1e5 N/mm and k_D = 10 N s/mm on the ~190 kg slider give sqrt(k_P/m) = 726 rad/s; a
sampled PD whose command acts in the same step (lockstep) is unstable at 1-2 kHz, marginal
at 5 kHz and stable at 10 kHz; with one step of delay it needs ~20 kHz. Hence the rig's
default control period of 1e-4 s in lockstep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vib_twin.models.errors import ModelError


@dataclass(frozen=True)
class YawReference:
    """Eqs. 2, 4, 5 in SI: amplitude (rad), angular frequency (rad/s), targets (m)."""

    amplitude: float = math.pi / 18  # 10 degrees
    frequency: float = math.pi  # rad/s: one period every 2 s
    equilibrium_x: float = 0.24e-3  # X-bar, the computed ball equilibrium (m)
    slider_target: float = 0.221  # x_Gd (m)
    arm: float = 0.137  # e: distance from the slider's centre of mass to E (m)

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "slider_target", "arm"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ModelError(f"yaw reference {name} = {value!r}; it must be > 0")
        if not math.isfinite(self.equilibrium_x):
            raise ModelError(f"yaw reference equilibrium_x = {self.equilibrium_x!r}")

    def yaw(self, t: float) -> tuple[float, float]:
        """phi_d and its rate at time t."""
        w = self.frequency
        return self.amplitude * math.sin(w * t), self.amplitude * w * math.cos(w * t)

    def point_e(self, t: float) -> tuple[float, float, float, float]:
        """Desired X_E, Z_E and their rates (eq. 5)."""
        phi, rate = self.yaw(t)
        r = self.slider_target + self.arm
        return (
            self.equilibrium_x + r * math.cos(phi),
            -r * math.sin(phi),
            -r * math.sin(phi) * rate,
            -r * math.cos(phi) * rate,
        )


@dataclass(frozen=True)
class PdPositionLaw:
    """Eq. 7: F = k_P (r_d - r) + k_D (v_d - v) on E's X and Z, saturated at force_limit."""

    proportional_gain: float = 1e8  # N/m (1e5 N/mm)
    derivative_gain: float = 1e4  # N s/m (10 N s/mm)
    force_limit: float = math.inf  # N, per actuator

    def __post_init__(self) -> None:
        for name in ("proportional_gain", "derivative_gain"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ModelError(f"{name} = {value!r}; it must be a finite number >= 0")
        if not self.force_limit > 0:
            raise ModelError(f"force_limit = {self.force_limit!r} N; it must be > 0")

    def command(
        self,
        desired: tuple[float, float, float, float],
        measured: tuple[float, float, float, float],
    ) -> tuple[float, float]:
        """(F_X, F_Z) from desired and measured (X_E, Z_E, X_E', Z_E').

        Refuses non-finite measurements (ModelError): a rig must never act on a NaN."""
        x, z, xd, zd = measured  # unrolled: a generator over 4 values costs ~1 us per step
        if not (math.isfinite(x) and math.isfinite(z) and math.isfinite(xd) and math.isfinite(zd)):
            raise ModelError(f"non-finite measurement {measured!r}; command refused")
        fx = self.proportional_gain * (desired[0] - x) + self.derivative_gain * (desired[2] - xd)
        fz = self.proportional_gain * (desired[1] - z) + self.derivative_gain * (desired[3] - zd)
        limit = self.force_limit  # min/max: np.clip's value, ~2 us cheaper per call
        return float(min(max(fx, -limit), limit)), float(min(max(fz, -limit), limit))


def sampled_pd_spectral_radius(
    mass: float,
    proportional_gain: float,
    derivative_gain: float,
    period: float,
    delay_steps: int = 0,
) -> float:
    """Spectral radius of a mass under a sampled PD with zero-order hold: < 1 is stable.

    ``delay_steps`` = 0 is lockstep (the command computed from the state at t_k acts over
    [t_k, t_k+1)); 1 is a command that acts one period later.
    """
    if not (mass > 0 and period > 0 and delay_steps >= 0):
        raise ModelError(
            f"mass = {mass!r} kg, period = {period!r} s, delay_steps = {delay_steps!r}: "
            "need mass > 0, period > 0, delay_steps >= 0"
        )
    h = period
    ad = np.array([[1.0, h], [0.0, 1.0]])
    bd = np.array([[h * h / (2 * mass)], [h / mass]])
    gain = np.array([[proportional_gain, derivative_gain]])
    if delay_steps == 0:
        closed = ad - bd @ gain
    else:
        # state [x_k, v_k, u_k, u_{k+1}, ...]: the command waits delay_steps periods
        n = 2 + delay_steps
        closed = np.zeros((n, n))
        closed[:2, :2] = ad
        closed[:2, 2:3] = bd
        for i in range(2, n - 1):
            closed[i, i + 1] = 1.0
        closed[n - 1, :2] = -gain[0]
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


@dataclass(frozen=True)
class YawTestController:
    """Eq. 7 on the path of eqs. 2-5: the yaw-test controller, as the node and the offline
    run both use it. Time is the command's stamp (s), so live and offline agree exactly."""

    reference: YawReference
    law: PdPositionLaw

    def command(self, t: float, measured: tuple[float, float, float, float]) -> tuple[float, float]:
        return self.law.command(self.reference.point_e(t), measured)
