"""Reflexion piping joint (ball in a housing, hollow slider in the ball), 7 DOF (seed 002).

Coordinates (seed Fig. 4): ``x = [X, Y, Z, x_G, phi, theta, psi]``: translation of the ball
centre in the housing frame {OXYZ} (m; Y is up, gravity along -Y), the slider's centre of
gravity G along the ball axis measured from the ball centre (m; x_G = d at the neutral
position), and yaw (about Y), pitch (about the yawed Z) and roll (about the body x axis) of
the ball (rad). The ball orientation is R = R_Y(phi) R_Z(theta) R_X(psi), so the ball axis is
u = [c(theta) c(phi), s(theta), -c(theta) s(phi)] (seed eq. 3).

Equation of motion (seed eq. 1), with the generalised pressure force written on the right:

    M(x) x'' + V(x, x') + C x' + K x + G(x) + S(x, x') = p(x) + B(x) u,   P(x) = -p(x)

Kinetics are re-derived, not copied: M = m2 Jb^T Jb + m1 Jv^T Jv + Jw^T I_T Jw from the ball
centre, slider G and body angular velocity Jacobians, and V = m1 Jv^T (Jv' x')
+ Jw^T (I_T Jw' x' + w x I_T w). That is the Lagrange result of the seed (its printed M is
reproduced exactly, see the tests) but avoids the OCR damage of the printed V (e.g. v5 and
v6 print x_G where x_G' is meant). Energy is conserved exactly by construction.

Pressure terms (seed appendix), with the corrections found when re-checking them:

* A51: the printed ``s(beta1)/2`` must read ``s(2 beta1)/2`` (as the alpha1 term beside it);
  only then does A51 have the limit 0 at theta = phi = 0 (the ball area split between the
  seal regions cannot depend on the direction from which zero tilt is approached).
* alpha1, beta1 (and y_c, z_c) are 0/0 at theta = phi = 0. They are evaluated through the
  identity 1 - c^2(theta) c^2(phi) = s^2(theta) + c^2(theta) s^2(phi) (no cancellation) and
  atan2 forms: alpha1 = atan2(s theta, c theta |s phi|), beta1 = atan2(c phi s theta,
  |s phi|). These equal the printed arcsines everywhere; at the single point 0 atan2 gives 0
  and A51 evaluates to its exact limit 0 (A51 = O(angle^2) around it), so no series branch is
  needed: the formula is continuous by construction. Tested at 1e-9, 1e-6 and 1e-4 rad.
* Lever arms: y_px, z_px, x_py, x_pz are printed as quotients by P_Bx, P_By, P_Bz, and P_By,
  P_Bz vanish with the angle (0/0). Only the products (the moments) enter p5..p7, so the
  numerators are used directly. Expanding the printed hat-terms, the terms in y-hat_1,
  z-hat_1 (hence y_c, z_c) and S-hat (hence alpha, beta, gamma1) cancel identically:
      P_Bx y_px = (P3 - P1 - P2) (8/3) R^3 s^2 th2 c th2 s theta c theta c phi
      P_Bx z_px = (P3 + P1 - P2) (8/3) R^3 s^2 th2 c th2 s phi c phi c theta
      P_By x_py = (P3 - P1 - P2) pi R^3 s^2 th2 c th2 s theta c theta
      P_Bz x_pz = -(P3 - P1 - P2) pi R^3 s^2 ph2 c ph2 s phi c phi
  (the last from the seed's rule "x_pz = x_py with P_By -> -P_Bz, theta -> phi"). The
  y-/z- sign difference of P1 is as printed; for Table 2 (P2 = P3) it makes the yaw and pitch
  restoring moments equal, as the axisymmetric seal layout (theta2 = phi2) requires, so it is
  kept. The tests evaluate the printed long forms against these.
* A_S = pi (d2^2 - d3^2) is printed; d2, d3 are diameters, so the annulus is
  pi/4 (d2^2 - d3^2). It is zero for Table 2 (pressure-balanced slider, seed section 2) and
  is only ever multiplied, never divided by.
* End stops: s4 = k_w eta + c_w eta' as printed would pull the slider back into the wall
  while it leaves it (the damper term outlasts the spring term); the contact force is clipped
  so that it can only push. Entry/exit are at x_G = d + x_BND1 and x_G = d + x_BND2.

Integrator. Default ``simulate(method="compiled")``: Hairer's DOP853 in machine code with
every stop entry/exit located and the integration restarted in the new contact mode
(models/reflexion_compiled.py). The scipy methods (``method`` "Radau", "DOP853", ...) remain as
references, on the compiled right-hand side for ``force`` None or :class:`HarmonicForce`.
Among them Radau suits the stiff resting contact: BDF and LSODA at rtol 1e-6 damp the lightly
damped ~1 kHz ball mode numerically, and DOP853 pays several times over for the resting contact.

Seal damping: c_eq = gamma k_eq / omega (hysteretic loss factor turned viscous). The seed
does not say which omega; its free response shows the ball X vibration at ~975 Hz, the only
mode the seals damp appreciably, so omega = 2 pi 975 rad/s (``damping_frequency``) makes the
viscous model exact (loss factor gamma, i.e. damping ratio gamma/2) at that mode.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.errors import ModelError
from vib_twin.models.linear import FloatArray
from vib_twin.models.modes import Mode, state_space_modes
from vib_twin.models.reflexion_compiled import (
    STATE_LAW,
    SimulationResult,
    derivative_of,
    force_arguments,
    integrate_on_grid,
    kernel_constants,
)

DOF_NAMES = ("ball_x", "ball_y", "ball_z", "slider_x", "ball_yaw", "ball_pitch", "ball_roll")
N_DOF = 7

# Unit conversions of Table 2, applied once in paper_parameters().
# Paper units per SI unit: dividing (not multiplying by 1e-3) gives the correctly rounded
# decimal (236.5 / 1e3 is 0.2365; 236.5 * 1e-3 is 0.23650000000000002), so the values equal
# what config/reflexion_joint.yaml writes.
MM_PER_M = 1e3
KG_MM2_PER_KG_M2 = 1e6
BAR = 1e5  # Pa
N_PER_MM2 = 1e6  # Pa
DEG = np.pi / 180.0

# Force at E: (t, state) -> [F_X, F_Y, F_Z, M_X, M_Y, M_Z] in N and N m (housing frame).
ForceAtE = Callable[[float, FloatArray], FloatArray]

# simulate(): default tolerances. atol = rtol * ATOL_SCALE: 1 mm, 10 mrad and 1 m/s, 10 rad/s
# of each coordinate and rate type.
COMPILED_RTOL = 1e-10
ATOL_SCALE = np.array([1e-3] * 4 + [1e-2] * 3 + [1.0] * 4 + [10.0] * 3)
OUTPUT_STEP = 1e-4  # s, the output grid of method "compiled" without t_eval


# Parameters (space-separated) that must be positive, or >= 0, and their unit.
_POSITIVE = (
    ("slider_mass ball_mass", "kg"),
    ("slider_inertia_x slider_inertia_y ball_inertia_x ball_inertia_y", "kg*m^2"),
    ("ball_radius slider_outer_diameter flange_bore", "m"),
    ("seal_modulus", "Pa"),
    ("seal_correction", ""),
    ("seal_height seal_thickness", "m"),
    ("damping_frequency", "rad/s"),
    ("d", "m"),
)
_NON_NEGATIVE = (
    ("slider_bore", "m"),
    ("loss_factor", ""),
    ("back_pressure_1 back_pressure_2 internal_pressure", "Pa"),
    ("e", "m"),
    ("contact_stiffness", "N/m"),
    ("contact_damping", "N*s/m"),
    ("gravity", "m/s^2"),
)


# What a failed static solution depends on: the parameters to check, by name.
_STATICS = (
    "the seals' stiffness (seal_modulus, seal_correction, seal_height, seal_thickness, "
    "ball_radius) must carry the weight (slider_mass, ball_mass, gravity) and the pressure "
    "loads (back_pressure_1, back_pressure_2, internal_pressure on slider_outer_diameter, "
    "flange_bore and the seal angles); check those"
)


@dataclass(frozen=True)
class ReflexionJointParameters:
    """Parameters in SI units (kg, m, kg m^2, Pa, rad, N/m, N s/m)."""

    slider_mass: float  # m1
    ball_mass: float  # m2
    slider_inertia_x: float  # I_Sx, about the slider axis
    slider_inertia_y: float  # I_Sy, transverse, about G
    ball_inertia_x: float  # I_Bx
    ball_inertia_y: float  # I_By
    ball_radius: float  # R
    slider_bore: float  # d1 (documentation only; no printed term uses it)
    slider_outer_diameter: float  # d2
    flange_bore: float  # d3
    flat_face_angle: float  # theta1
    seal_pitch_angle: float  # theta2
    seal_yaw_angle: float  # phi2
    loss_factor: float  # gamma of the seal material
    back_pressure_1: float  # P1
    back_pressure_2: float  # P2
    internal_pressure: float  # P3
    e: float  # G to E
    d: float  # C to G
    stroke_min: float  # x_BND1 (relative to x_G = d)
    stroke_max: float  # x_BND2
    contact_stiffness: float  # k_w
    contact_damping: float  # c_w
    seal_modulus: float  # E
    seal_correction: float  # c_e
    seal_height: float  # H
    seal_thickness: float  # T
    damping_frequency: float = 2 * np.pi * 975.0  # omega in c_eq = gamma k_eq / omega
    gravity: float = STANDARD_GRAVITY

    def __post_init__(self) -> None:
        for names, unit in _POSITIVE:
            for name in names.split():
                value = getattr(self, name)
                if not np.isfinite(value) or value <= 0:
                    raise ModelError(f"{name} = {value!r} {unit}; it must be a positive number")
        for names, unit in _NON_NEGATIVE:
            for name in names.split():
                value = getattr(self, name)
                if not np.isfinite(value) or value < 0:
                    raise ModelError(f"{name} = {value!r} {unit}; it must be >= 0")
        for name in ("flat_face_angle", "seal_pitch_angle", "seal_yaw_angle"):
            value = getattr(self, name)
            if not np.isfinite(value) or not 0 < value < np.pi / 2:
                raise ModelError(f"{name} = {value!r} rad; it must lie in (0, pi/2)")
        if not (np.isfinite(self.stroke_min) and np.isfinite(self.stroke_max)) or not (
            self.stroke_min < 0 < self.stroke_max
        ):
            raise ModelError(
                f"stroke_min = {self.stroke_min!r} m, stroke_max = {self.stroke_max!r} m; need "
                "stroke_min < 0 < stroke_max (the neutral x_G = d lies inside the stroke)"
            )
        if self.d + self.stroke_min <= 0:
            raise ModelError(
                f"d + stroke_min = {self.d + self.stroke_min!r} m; the slider's G must stay "
                "ahead of the ball centre (d + stroke_min > 0)"
            )
        if self.slider_outer_diameter < self.slider_bore:
            raise ModelError(
                f"slider_outer_diameter = {self.slider_outer_diameter!r} m is below "
                f"slider_bore = {self.slider_bore!r} m"
            )

    @property
    def seal_stiffness_per_length(self) -> float:
        """k_eq = c_e E H^3 / (4 T^3), N/m per m of seal."""
        return float(
            self.seal_correction
            * self.seal_modulus
            * self.seal_height**3
            / (4.0 * self.seal_thickness**3)
        )

    @property
    def seal_damping_per_length(self) -> float:
        """c_eq = gamma k_eq / omega, N s/m per m of seal."""
        return self.loss_factor * self.seal_stiffness_per_length / self.damping_frequency

    @property
    def slider_step_area(self) -> float:
        """A_S, the slider's net pressure area; pi/4 (d2^2 - d3^2) since d2, d3 are diameters."""
        return float(np.pi / 4.0 * (self.slider_outer_diameter**2 - self.flange_bore**2))


def paper_parameters() -> ReflexionJointParameters:
    """Table 2 of the seed, converted to SI here (and only here)."""
    return ReflexionJointParameters(
        slider_mass=189.6,
        ball_mass=102.1,
        slider_inertia_x=4.87e6 / KG_MM2_PER_KG_M2,
        slider_inertia_y=6.42e6 / KG_MM2_PER_KG_M2,
        ball_inertia_x=1.47e6 / KG_MM2_PER_KG_M2,
        ball_inertia_y=6.78e5 / KG_MM2_PER_KG_M2,
        ball_radius=180.0 / MM_PER_M,
        slider_bore=174.7 / MM_PER_M,
        slider_outer_diameter=236.5 / MM_PER_M,
        flange_bore=236.5 / MM_PER_M,
        flat_face_angle=42.0 * DEG,
        seal_pitch_angle=65.0 * DEG,
        seal_yaw_angle=65.0 * DEG,
        loss_factor=0.01,
        back_pressure_1=100.0 * BAR,
        back_pressure_2=200.0 * BAR,
        internal_pressure=200.0 * BAR,
        e=137.0 / MM_PER_M,
        d=220.0 / MM_PER_M,
        stroke_min=-73.0 / MM_PER_M,
        stroke_max=1.0 / MM_PER_M,
        contact_stiffness=3.8e11,  # kg/s^2 = N/m
        contact_damping=1.7e7,  # kg/s = N s/m
        seal_modulus=2e5 * N_PER_MM2,
        seal_correction=1.1,
        seal_height=2.2 / MM_PER_M,
        seal_thickness=5.0 / MM_PER_M,
    )


@dataclass(frozen=True)
class HarmonicForce:
    """[F_X, F_Y, F_Z, M_X, M_Y, M_Z] = amplitude sin(2 pi frequency t) at E (N, N m): the
    forced scenarios' load, in a form the compiled integrator evaluates itself."""

    amplitude: tuple[float, ...]  # 6 values
    frequency_hz: float

    def __post_init__(self) -> None:
        if len(self.amplitude) != 6 or not all(math.isfinite(v) for v in self.amplitude):
            raise ModelError(f"force amplitude {self.amplitude!r}: need 6 finite values")
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz >= 0):
            raise ModelError(f"force frequency = {self.frequency_hz!r} Hz; it must be >= 0")

    @property
    def omega(self) -> float:
        return 2 * math.pi * self.frequency_hz

    def __call__(self, t: float, state: FloatArray | None = None) -> FloatArray:
        result: FloatArray = np.array(self.amplitude) * math.sin(self.omega * t)
        return result


@dataclass(frozen=True)
class _Kinematics:
    jv: FloatArray  # (3, 7) slider G velocity Jacobian
    jw: FloatArray  # (3, 7) body-frame angular velocity Jacobian
    axis: FloatArray  # (3,) ball axis u


def _kinematics(q: FloatArray) -> _Kinematics:
    xg, phi, th, psi = q[3], q[4], q[5], q[6]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    cp, sp = np.cos(psi), np.sin(psi)
    u = np.array([ct * cf, st, -ct * sf])
    u_phi = np.array([-ct * sf, 0.0, -ct * cf])
    u_th = np.array([-st * cf, ct, st * sf])
    jv = np.zeros((3, N_DOF))
    jv[:, :3] = np.eye(3)
    jv[:, 3] = u
    jv[:, 4] = xg * u_phi
    jv[:, 5] = xg * u_th
    # Body-frame components of phi' e_Y + theta' R_Y e_Z + psi' u (R = R_Y R_Z R_X).
    jw = np.zeros((3, N_DOF))
    jw[:, 4] = [st, ct * cp, -ct * sp]
    jw[:, 5] = [0.0, sp, cp]
    jw[:, 6] = [1.0, 0.0, 0.0]
    return _Kinematics(jv=jv, jw=jw, axis=u)


class ReflexionJointModel:
    """Nonlinear 7-DOF model: right-hand side, equilibrium, linearisation, modes, simulation."""

    dof_names = DOF_NAMES

    def __init__(self, parameters: ReflexionJointParameters | None = None):
        self.parameters = paper_parameters() if parameters is None else parameters
        p = self.parameters
        self._i_tx = p.slider_inertia_x + p.ball_inertia_x
        self._i_ty = p.slider_inertia_y + p.ball_inertia_y
        self._inertia_body = np.diag([self._i_tx, self._i_ty, self._i_ty])
        r = p.ball_radius
        th2 = p.seal_pitch_angle
        keq, ceq = p.seal_stiffness_per_length, p.seal_damping_per_length
        # Seal-ring stiffness (appendix K, C): axial from the two seal circles, radial from
        # the seals' lengths in the transverse directions.
        k_ax = 4 * np.pi * keq * r * np.sin(th2) * np.cos(th2)
        k_rad = 4 * keq * r * (2 * np.sin(th2) ** 2 + 1)
        c_ax = 4 * np.pi * ceq * r * np.sin(th2) * np.cos(th2)
        c_rad = 4 * ceq * r * (2 * np.sin(th2) ** 2 + 1)
        self.stiffness = np.diag([k_ax, k_rad, k_rad, 0.0, 0.0, 0.0, 0.0])
        self.damping = np.diag([c_ax, c_rad, c_rad, 0.0, 0.0, 0.0, 0.0])
        self.rhs_evaluations = 0
        self._constants = kernel_constants(self)

    # -- terms of eq. (1) ------------------------------------------------------------------

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        p = self.parameters
        kin = _kinematics(np.asarray(q, dtype=float))
        m: FloatArray = p.slider_mass * kin.jv.T @ kin.jv + kin.jw.T @ self._inertia_body @ kin.jw
        m[:3, :3] += p.ball_mass * np.eye(3)
        return m

    def velocity_forces(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """V(x, x'): Coriolis and centrifugal terms (left-hand side)."""
        p = self.parameters
        xg, phi, th, psi = q[3], q[4], q[5], q[6]
        xgd, phid, thd, psid = qd[3], qd[4], qd[5], qd[6]
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
        cp, sp = np.cos(psi), np.sin(psi)
        kin = _kinematics(q)
        u_phi = np.array([-ct * sf, 0.0, -ct * cf])
        u_th = np.array([-st * cf, ct, st * sf])
        u_pp = np.array([-ct * cf, 0.0, ct * sf])
        u_tt = np.array([-ct * cf, -st, ct * sf])
        u_pt = np.array([st * sf, 0.0, st * cf])
        udot = u_phi * phid + u_th * thd
        a_quad = 2 * xgd * udot + xg * (u_pp * phid**2 + 2 * u_pt * phid * thd + u_tt * thd**2)
        w = kin.jw @ qd
        jw_dot_qd = phid * np.array(
            [ct * thd, -st * thd * cp - ct * sp * psid, st * thd * sp - ct * cp * psid]
        ) + thd * np.array([0.0, cp * psid, -sp * psid])
        iw = self._inertia_body @ w
        v: FloatArray = p.slider_mass * kin.jv.T @ a_quad + kin.jw.T @ (
            self._inertia_body @ jw_dot_qd + np.cross(w, iw)
        )
        return v

    def gravity_forces(self, q: FloatArray) -> FloatArray:
        """G(x) = grad of m_T g Y + m1 g x_G s(theta) (left-hand side)."""
        p = self.parameters
        g = p.gravity
        m1, mt = p.slider_mass, p.slider_mass + p.ball_mass
        out = np.zeros(N_DOF)
        out[1] = mt * g
        out[3] = m1 * g * np.sin(q[5])
        out[5] = m1 * g * q[3] * np.cos(q[5])
        return out

    def pressure_areas(self, phi: float, theta: float) -> tuple[float, float, float]:
        """(A51, A53, P_Bx) with A51 in the corrected, 0/0-free form (module docstring)."""
        p = self.parameters
        r = p.ball_radius
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
        # 1 - c^2 th c^2 ph without cancellation; sign of the roots as in the arcsines.
        alpha1 = np.arctan2(st, ct * abs(sf))
        beta1 = np.arctan2(cf * st, abs(sf))
        a51 = -(r**2) / 2 * (
            cf * (np.pi / 2 - alpha1 - np.sin(2 * alpha1) / 2)
            + ct * (beta1 + np.sin(2 * beta1) / 2)  # printed s(beta1)/2: misprint
        ) + np.pi * r**2 / 4 * (3 - cf - ct)
        s2t2 = np.sin(p.seal_pitch_angle) ** 2
        a53 = np.pi * r**2 * (s2t2 * ct * cf - np.sin(p.flat_face_angle) ** 2)
        a52 = np.pi * r**2 * np.cos(p.flat_face_angle) ** 2 - a51 - a53
        a61 = np.pi * r**2 * (1 - s2t2 * ct * cf) - a51
        a62 = a51
        p1, p2, p3 = p.back_pressure_1, p.back_pressure_2, p.internal_pressure
        pbx = p1 * (a51 - a61) + p2 * (a52 - a62) + p3 * a53
        return float(a51), float(a53), float(pbx)

    def pressure_forces(self, q: FloatArray) -> FloatArray:
        """p(x) = -P(x): generalised force of the internal and back pressures (right side)."""
        p = self.parameters
        x, y, z = q[0], q[1], q[2]
        phi, th, psi = q[4], q[5], q[6]
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
        cp, sp = np.cos(psi), np.sin(psi)
        r = p.ball_radius
        p1, p2, p3 = p.back_pressure_1, p.back_pressure_2, p.internal_pressure
        _, _, pbx = self.pressure_areas(phi, th)
        t2, f2 = p.seal_pitch_angle, p.seal_yaw_angle
        pby = ((p1 - p2) * np.cos(t2) ** 2 - p3 * np.sin(t2) ** 2) * np.pi * r**2 * st
        pbz = ((p2 - p1) * np.cos(f2) ** 2 + p3 * np.sin(f2) ** 2) * np.pi * r**2 * sf
        n_ypx, n_zpx, n_xpy, n_xpz = self._moment_numerators(phi, th)
        a_s = p.slider_step_area
        out = np.zeros(N_DOF)
        out[0] = (
            pbx * ct * cf
            + pby * (-st * cf * cp + sp * sf)
            + pbz * (sp * st * cf + cp * sf)
            + p3 * a_s * ct * cf
        )
        out[1] = pbx * st + pby * cp * ct - pbz * sp * ct + p3 * a_s * st
        out[2] = (
            -pbx * ct * sf
            + pby * (st * sf * cp + sp * cf)
            + pbz * (-sp * st * sf + cp * cf)
            - p3 * a_s * ct * sf
        )
        out[3] = p3 * a_s
        out[4] = (
            pbx * (-ct * sf * x - ct * cf * z)
            + n_zpx * cp * ct
            + n_ypx * sp * ct
            + pby * ((st * sf * cp + ct * sp) * x + (cp * st * cf - sp * sf) * z)
            - n_xpy * sp * ct
            + pbz * ((-st * sf * sp + cf * cp) * x - (sp * st * cf + cp * sf) * z)
            - n_xpz * cp * ct
        )
        out[5] = (
            pbx * (-st * cf * x + ct * y + st * sf * z)
            + n_zpx * sp
            - n_ypx * cp
            + pby * (-ct * cf * cp * x - st * cp * y + ct * sf * cp * z)
            + n_xpy * cp
            + pbz * (sp * ct * cf * x + sp * st * y - sp * ct * sf * z)
            - n_xpz * sp
        )
        out[6] = pby * (
            (st * cf * sp + cp * sf) * x - sp * ct * y + (-sp * st * sf + cp * cf) * z
        ) + pbz * ((st * cf * cp - sp * sf) * x - cp * ct * y - (cp * st * sf + sp * cf) * z)
        return out

    def _moment_numerators(self, phi: float, theta: float) -> tuple[float, float, float, float]:
        """P_Bx y_px, P_Bx z_px, P_By x_py, P_Bz x_pz in closed form (module docstring)."""
        p = self.parameters
        r3 = p.ball_radius**3
        p1, p2, p3 = p.back_pressure_1, p.back_pressure_2, p.internal_pressure
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
        kt = np.sin(p.seal_pitch_angle) ** 2 * np.cos(p.seal_pitch_angle)
        kf = np.sin(p.seal_yaw_angle) ** 2 * np.cos(p.seal_yaw_angle)
        n_ypx = (p3 - p1 - p2) * 8 / 3 * r3 * kt * st * ct * cf
        n_zpx = (p3 + p1 - p2) * 8 / 3 * r3 * kt * sf * cf * ct
        n_xpy = (p3 - p1 - p2) * np.pi * r3 * kt * st * ct
        n_xpz = -(p3 - p1 - p2) * np.pi * r3 * kf * sf * cf
        return float(n_ypx), float(n_zpx), float(n_xpy), float(n_xpz)

    def contact_force(self, q: FloatArray, qd: FloatArray) -> float:
        """s4 (left-hand side): end-stop reaction on x_G, zero inside the stroke, push-only."""
        p = self.parameters
        lo, hi = p.d + p.stroke_min, p.d + p.stroke_max
        xg, xgd = float(q[3]), float(qd[3])
        if xg > hi:
            return max(p.contact_stiffness * (xg - hi) + p.contact_damping * xgd, 0.0)
        if xg < lo:
            return min(p.contact_stiffness * (xg - lo) + p.contact_damping * xgd, 0.0)
        return 0.0

    def input_matrix(self, q: FloatArray) -> FloatArray:
        """B(x): generalised forces of a force and moment at E (seed appendix, = J_E^T)."""
        p = self.parameters
        xg, phi, th = q[3], q[4], q[5]
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
        le = xg + p.e
        b = np.zeros((N_DOF, 6))
        b[:3, :3] = np.eye(3)
        b[3, :3] = [ct * cf, st, -ct * sf]
        b[4, :] = [-le * ct * sf, 0.0, -le * ct * cf, 0.0, 1.0, 0.0]
        b[5, :] = [-le * st * cf, le * ct, le * st * sf, sf, 0.0, cf]
        b[6, 3:] = [ct * cf, st, -ct * sf]
        return b

    def static_forces(self, q: FloatArray) -> FloatArray:
        """K x + G(x) - p(x): configuration-dependent left-hand side without contact."""
        q = np.asarray(q, dtype=float)
        out: FloatArray = self.stiffness @ q + self.gravity_forces(q) - self.pressure_forces(q)
        return out

    def accelerations(
        self,
        q: FloatArray,
        qd: FloatArray,
        u: FloatArray | None = None,
        contact_mode: int | None = None,
    ) -> FloatArray:
        """x'' from eq. (1). ``contact_mode`` None: contact law from the state; 0: open;
        +1/-1: closed on the outer/inner stop (unclipped spring-damper, smooth in a segment)."""
        rhs: FloatArray = -self.velocity_forces(q, qd) - self.damping @ qd - self.static_forces(q)
        if contact_mode is None:
            rhs[3] -= self.contact_force(q, qd)
        elif contact_mode != 0:
            rhs[3] -= contact_mode * self._contact_push(q, qd, contact_mode)
        if u is not None:
            rhs += self.input_matrix(q) @ np.asarray(u, dtype=float)
        acc: FloatArray = np.asarray(np.linalg.solve(self.mass_matrix(q), rhs), dtype=np.float64)
        return acc

    def rhs(
        self,
        t: float,
        state: FloatArray,
        force_at_e: FloatArray | None = None,
        contact_mode: int | None = None,
    ) -> FloatArray:
        """First-order form d/dt [x, x'] for a state of 14 values."""
        self.rhs_evaluations += 1
        q, qd = state[:N_DOF], state[N_DOF:]
        return np.concatenate([qd, self.accelerations(q, qd, force_at_e, contact_mode)])

    def _contact_push(self, q: FloatArray, qd: FloatArray, side: int) -> float:
        """Spring-damper push f = k_w eta + c_w eta' of the stop on ``side`` (+1 outer,
        -1 inner), eta = penetration (> 0 inside the stop); the clipped law is max(f, 0)."""
        p = self.parameters
        level = p.d + p.stroke_max if side > 0 else p.d + p.stroke_min
        eta, eta_dot = side * (float(q[3]) - level), side * float(qd[3])
        return p.contact_stiffness * eta + p.contact_damping * eta_dot

    def _contact_mode_of(self, state: FloatArray) -> int:
        q, qd = state[:N_DOF], state[N_DOF:]
        p = self.parameters
        for side in (1, -1):
            level = p.d + p.stroke_max if side > 0 else p.d + p.stroke_min
            if side * (float(q[3]) - level) > 0 and self._contact_push(q, qd, side) > 0:
                return side
        return 0

    def energy(self, state: FloatArray) -> float:
        """Kinetic + seal-spring + gravity energy (conserved without damping/pressure/contact)."""
        p = self.parameters
        q, qd = state[:N_DOF], state[N_DOF:]
        kinetic = 0.5 * qd @ self.mass_matrix(q) @ qd
        spring = 0.5 * q @ self.stiffness @ q
        mt = p.slider_mass + p.ball_mass
        grav = p.gravity * (mt * q[1] + p.slider_mass * q[3] * np.sin(q[5]))
        return float(kinetic + spring + grav)

    # -- statics and linearisation ---------------------------------------------------------

    def equilibrium(self, roll: float = 0.0) -> FloatArray:
        """Static solution with pressures on (7 values).

        Gravity pitches the ball nose down and the unrestrained slider then slides outward to
        the stop at x_G = d + x_BND2 (seed: x_G = 221 mm), so the slider rests on the stop and
        the equation for x_G is the contact balance. Roll is neutral (no roll stiffness at
        phi = Z = 0) and is held at ``roll``.
        """
        p = self.parameters
        q = np.zeros(N_DOF)
        q[3] = p.d + p.stroke_max
        q[6] = roll
        free = [0, 1, 2, 4, 5]
        # Newton on the smooth DOFs with x_G on the stop; contact penetration added after.
        for _ in range(50):
            res = self.static_forces(q)[free]
            jac = self._static_jacobian(q)[np.ix_(free, free)]
            try:
                step = np.linalg.solve(jac, -res)
            except np.linalg.LinAlgError:
                raise ModelError(
                    f"no static equilibrium (singular stiffness); {_STATICS}"
                ) from None
            q[free] += step
            if np.all(np.abs(step[:3]) < 1e-13) and np.all(np.abs(step[3:]) < 1e-11):
                break
        else:
            raise ModelError(f"no static equilibrium (Newton did not converge); {_STATICS}")
        # Slider on a stop: its load m1 g s(theta) must press it onto the stop.
        load = self.static_forces(q)[3]
        kw = p.contact_stiffness
        if load < 0 and kw > 0:
            q[3] += -load / kw
        elif load > 0 and kw > 0:
            q[3] = p.d + p.stroke_min - load / kw
            return self.equilibrium_with_slider_at(q[3], roll)
        return q

    def equilibrium_with_slider_at(self, xg: float, roll: float = 0.0) -> FloatArray:
        """Static solution of the ball DOFs with the slider held at x_G = xg."""
        q = np.zeros(N_DOF)
        q[3], q[6] = xg, roll
        free = [0, 1, 2, 4, 5]
        import scipy.optimize  # here: the registry imports this module for every twin

        sol = scipy.optimize.root(self._static_res, np.zeros(5), args=(xg, roll), method="hybr")
        if not sol.success:
            raise ModelError(
                f"no static equilibrium with the slider at x_G = {float(xg):.6g} m "
                f"({' '.join(str(sol.message).split())}); {_STATICS}"
            )
        q[free] = sol.x
        return q

    def _static_res(self, z: FloatArray, xg: float, roll: float) -> FloatArray:
        q = np.array([z[0], z[1], z[2], xg, z[3], z[4], roll])
        return self.static_forces(q)[[0, 1, 2, 4, 5]]

    def _static_jacobian(self, q: FloatArray) -> FloatArray:
        # Central differences; steps scaled to the DOF type (m vs rad).
        jac = np.zeros((N_DOF, N_DOF))
        steps = np.array([1e-7, 1e-7, 1e-7, 1e-6, 1e-6, 1e-6, 1e-6])
        for j in range(N_DOF):
            dq = np.zeros(N_DOF)
            dq[j] = steps[j]
            jac[:, j] = (self.static_forces(q + dq) - self.static_forces(q - dq)) / (2 * steps[j])
        return jac

    def linearize(
        self, x0: FloatArray, contact: bool | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(M, C, K) of the small motion about the configuration x0 at rest.

        V is quadratic in the velocities, so it adds nothing at rest. K includes the
        (non-symmetric) pressure stiffness. The end stop is piecewise linear; ``contact``
        None = closed if x0 penetrates a stop, True/False forces it.
        """
        p = self.parameters
        q = np.asarray(x0, dtype=float)
        k = self._static_jacobian(q)
        c = self.damping.copy()
        if contact is None:
            contact = not (p.d + p.stroke_min <= q[3] <= p.d + p.stroke_max)
        if contact:
            k[3, 3] += p.contact_stiffness
            c[3, 3] += p.contact_damping
        return self.mass_matrix(q), c, k

    def modes(self, x0: FloatArray | None = None, contact: bool = False) -> list[Mode]:
        """Modes about x0 (default: the equilibrium), ascending in |s|.

        Default ``contact=False``: the slider is off the stop during vibration (the seed's
        free response: the ~975 Hz ball vibration accelerates the ball ~1000 g, far beyond
        the m1 g s(theta) that presses the slider on the stop). Then x_G has no stiffness and
        gravity couples it to pitch with negative stiffness: the slider slides down a tilted
        pipe, real eigenvalues +-s, one divergent and one overdamped entry. The pressure
        stiffness is circulatory (K not symmetric: ball_y/z -> pitch/yaw and back with
        opposite signs), so the seal damping of the ball translations makes the pitch and yaw
        pairs grow very slowly (Re s proportional to that damping): divergent, not
        oscillatory. Modes come from the state-space eigenvalues since K is not symmetric.
        """
        q = self.equilibrium() if x0 is None else np.asarray(x0, dtype=float)
        m, c, k = self.linearize(q, contact=contact)
        return state_space_modes(m, c, k, DOF_NAMES)

    # -- time simulation -------------------------------------------------------------------

    def _contact_events(
        self, state: FloatArray, mode: int | None, known: tuple[int, bool] | None
    ) -> tuple[list[_SwitchEvent], list[tuple[int, tuple[int, bool] | None]]]:
        """Switching surfaces of the hybrid contact model and what follows each.

        Closed on a stop: leave when the push falls through zero (the stop would pull).
        Open: enter when the penetration rises through zero; if already inside the stop
        region (a slider that separated with eta > 0), enter when the push rises through zero
        and re-arm when eta falls through zero. ``known`` = (side, inside) overrides the
        sign test of eta on the side just switched: at an event eta is ~0 to round-off, and
        re-reading its sign could re-arm the surface just crossed (endless restarts).
        Returned per event: (next mode, next ``known``).
        """
        if mode is None:
            return [], []
        if mode != 0:
            return [_SwitchEvent(self, mode, "push", -1.0)], [(0, (mode, True))]
        events: list[_SwitchEvent] = []
        after: list[tuple[int, tuple[int, bool] | None]] = []
        q = state[:N_DOF]
        p = self.parameters
        for side in (1, -1):
            level = p.d + p.stroke_max if side > 0 else p.d + p.stroke_min
            inside = side * (float(q[3]) - level) > 0
            if known is not None and known[0] == side:
                inside = known[1]
            if inside:
                events += [
                    _SwitchEvent(self, side, "push", 1.0),
                    _SwitchEvent(self, side, "gap", -1.0),
                ]
                after += [(side, None), (0, (side, False))]
            else:
                events.append(_SwitchEvent(self, side, "gap", 1.0))
                after.append((side, None))
        return events, after

    def simulate(
        self,
        t_span: tuple[float, float],
        x0: FloatArray,
        force: ForceAtE | None = None,
        method: str = "compiled",
        rtol: float | None = None,
        atol: FloatArray | None = None,
        t_eval: FloatArray | None = None,
        max_step: float = np.inf,
        split_at_contact: bool = True,
    ) -> SimulationResult:
        """Integrate from state x0 (14 values) over t_span (s).

        ``force(t, state)`` gives [F_X, F_Y, F_Z, M_X, M_Y, M_Z] at E. With
        ``split_at_contact`` the end stops are a hybrid model: each entry/exit is located by
        root finding and the integration restarts there with the contact mode fixed, so no
        step straddles a kink or the damper's force jump at impact. Without it, the state-
        based (clipped) law is integrated as is and step control has to find the kinks.

        Default ``method="compiled"``, rtol 1e-10 (module docstring, "Integrator"): DOP853
        in machine code, outputs on a uniform grid (``t_eval`` equally spaced from
        t_span[0], default every 0.1 ms), ``force`` None or a :class:`HarmonicForce`.
        Otherwise a ``scipy.integrate.solve_ivp`` method (default rtol 1e-6 there): Radau
        for the stiff resting contact (BDF/LSODA at that tolerance add numerical damping to
        the lightly damped ~1 kHz ball mode), DOP853 for windows without contact, any
        ``force(t, state)``. ``atol`` defaults to rtol * ATOL_SCALE.
        """
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (2 * N_DOF,):
            raise ModelError(f"x0 has shape {x0.shape}; the state needs 14 values [x, x']")
        if not t_span[1] > t_span[0]:
            raise ModelError(f"t_span = {t_span!r}; the end must be after the start")
        if rtol is None:
            rtol = COMPILED_RTOL if method == "compiled" else 1e-6
        if atol is None:
            atol = rtol * ATOL_SCALE
        if method == "compiled":
            return self._simulate_compiled(
                t_span, x0, force, rtol, atol, t_eval, max_step, split_at_contact
            )

        import scipy.integrate  # here: the registry imports this module for every twin

        compiled = force is None or isinstance(force, HarmonicForce)
        k = self._constants
        drive = force_arguments(force if isinstance(force, HarmonicForce) else None)

        def fun(t: float, s: FloatArray, mode: int | None) -> FloatArray:
            if compiled:  # the same equations as ``rhs``, ~100x cheaper (tested to 1e-15)
                self.rhs_evaluations += 1
                code = STATE_LAW if mode is None else mode
                return derivative_of(k, t, s, drive, code)
            u = None if force is None else force(t, s)
            return self.rhs(t, s, u, mode)

        start_count = self.rhs_evaluations
        t_now, x_now, t_end = float(t_span[0]), x0, float(t_span[1])
        mode: int | None = self._contact_mode_of(x0) if split_at_contact else None
        known: tuple[int, bool] | None = None
        times: list[FloatArray] = []
        states: list[FloatArray] = []
        short_segments = 0
        switches: list[tuple[float, float]] = []  # (time, new mode) of each mode change
        while True:
            events, next_modes = self._contact_events(x_now, mode, known)
            seg_eval = None if t_eval is None else t_eval[(t_eval >= t_now) & (t_eval <= t_end)]
            sol = scipy.integrate.solve_ivp(
                fun,
                (t_now, t_end),
                x_now,
                method=method,
                rtol=rtol,
                atol=atol,
                t_eval=seg_eval,
                max_step=max_step,
                # scipy's first-step guess from tiny atol can overflow the trial state; the
                # fastest dynamics (~1 kHz ball, ~40 kHz contact) need micro-steps anyway.
                first_step=min(1e-6, t_end - t_now),
                events=events or None,
                args=(mode,),
            )
            if not sol.success:
                raise ModelError(f"simulation with method = {method!r} failed: {sol.message}")
            # a segment between two contact events may hold no t_eval point (then y is [])
            seg_t = np.asarray(sol.t, dtype=float)
            seg_y = np.asarray(sol.y, dtype=float).reshape(x_now.size, seg_t.size).T
            if times and times[-1].size and seg_t.size and seg_t[0] == times[-1][-1]:
                seg_t, seg_y = seg_t[1:], seg_y[1:]
            times.append(seg_t)
            states.append(seg_y)
            if sol.status != 1:  # reached t_end
                break
            hit = next(k for k, te in enumerate(sol.t_events) if te.size)
            t_hit = float(sol.t_events[hit][0])
            short_segments = short_segments + 1 if t_hit - t_now < 1e-12 else 0
            if short_segments > 100:
                raise ModelError(f"contact chatter at t = {t_hit!r} s: the stop switches endlessly")
            if next_modes[hit][0] != mode:  # not a re-arm inside the stop region
                switches.append((t_hit, float(next_modes[hit][0])))
            t_now, (mode, known) = t_hit, next_modes[hit]
            x_now = np.asarray(sol.y_events[hit][0], dtype=float)
            if t_eval is None:
                times.append(np.array([t_now]))
                states.append(x_now[None, :])
            if t_now >= t_end:
                break
        return SimulationResult(
            time=np.concatenate(times),
            state=np.concatenate(states),
            rhs_evaluations=self.rhs_evaluations - start_count,
            method=method,
            contact_switches=len(switches),
            switch_log=np.array(switches, dtype=np.float64).reshape(-1, 2),
        )

    def _simulate_compiled(
        self,
        t_span: tuple[float, float],
        x0: FloatArray,
        force: ForceAtE | None,
        rtol: float,
        atol: FloatArray,
        t_eval: FloatArray | None,
        max_step: float,
        split_at_contact: bool,
    ) -> SimulationResult:
        """``simulate(method="compiled")``: checks the grid, runs ``integrate_on_grid``."""
        if force is not None and not isinstance(force, HarmonicForce):
            raise ModelError(
                "method 'compiled' evaluates the force itself: pass force=None or a "
                "HarmonicForce (any other force(t, state): a scipy method such as 'Radau')"
            )
        if not (rtol > 0 and max_step > 0):
            raise ModelError(f"rtol = {rtol!r}, max_step = {max_step!r}: both must be > 0")
        t0, t1 = float(t_span[0]), float(t_span[1])
        if t_eval is None:
            n = max(1, math.ceil((t1 - t0) / OUTPUT_STEP - 1e-9))
            times = t0 + (t1 - t0) * np.arange(n + 1, dtype=np.float64) / n
        else:
            times = np.asarray(t_eval, dtype=np.float64)
            n = times.size - 1
            if times.ndim != 1 or n < 1:
                raise ModelError("method 'compiled': t_eval needs two or more times")
            spacing = (times[-1] - times[0]) / n
            uniform = spacing > 0 and np.allclose(np.diff(times), spacing, rtol=1e-9, atol=0.0)
            span = max(abs(t0), abs(t1), t1 - t0)
            if not uniform or abs(times[0] - t0) > 1e-12 * span or times[-1] > t1 + 1e-12 * span:
                raise ModelError(
                    "method 'compiled' outputs on a uniform grid: t_eval must be equally "
                    f"spaced from t_span[0] = {t0!r} s to at most t_span[1] = {t1!r} s (other "
                    "grids: a scipy method such as 'Radau')"
                )
        run = integrate_on_grid(
            self._constants, x0, times, force, split_at_contact, rtol, atol, max_step
        )
        self.rhs_evaluations += run.rhs_evaluations
        return run

    def compiled_rhs(
        self, force: HarmonicForce | None = None, contact_mode: int | None = None
    ) -> Callable[[float, FloatArray], FloatArray]:
        """``rhs(t, state)`` by the compiled kernel method "compiled" steps (for solve_ivp).

        ``contact_mode`` as in :meth:`accelerations` (None: the clipped law from the state).
        """
        k = self._constants
        drive = force_arguments(force)
        mode = STATE_LAW if contact_mode is None else int(contact_mode)

        def rhs(t: float, state: FloatArray) -> FloatArray:
            y = np.asarray(state, dtype=np.float64)
            return derivative_of(k, float(t), y, drive, mode)

        return rhs


class _SwitchEvent:
    """Terminal event g(state) = 0 crossed in ``direction``; g is the gap x_G - level
    (``kind`` "gap") or the stop's push k_w eta + c_w eta' (``kind`` "push")."""

    terminal = True

    def __init__(self, model: ReflexionJointModel, side: int, kind: str, direction: float):
        self.model, self.side, self.kind, self.direction = model, side, kind, direction

    def __call__(self, t: float, state: FloatArray, mode: int | None = None) -> float:
        q, qd = state[:N_DOF], state[N_DOF:]
        if self.kind == "push":
            return self.model._contact_push(q, qd, self.side)
        p = self.model.parameters
        level = p.d + p.stroke_max if self.side > 0 else p.d + p.stroke_min
        return float(self.side * (q[3] - level))


def restoring_moments(
    model: ReflexionJointModel, angles: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Pressure moments (N m) about yaw and pitch at the given angles (rad), the ball
    centred and the slider at d, the other angle zero (seed Figs. 5-6). A restoring moment
    opposes the angle and vanishes at zero."""
    d = model.parameters.d
    yaw = np.empty(len(angles))
    pitch = np.empty(len(angles))
    for i, a in enumerate(np.asarray(angles, dtype=float)):
        q = np.zeros(N_DOF)
        q[3], q[4] = d, a
        yaw[i] = model.pressure_forces(q)[4]
        q[4], q[5] = 0.0, a
        pitch[i] = model.pressure_forces(q)[5]
    return yaw, pitch
