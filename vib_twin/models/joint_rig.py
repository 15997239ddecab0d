"""The durability rig of seed 002 §5: the joint held at Y = Z = theta = psi = 0 (eq. 6).

The rig's structure holds four coordinates; X (ball), x_G (slider) and phi (yaw) stay free
and are driven by the two actuator forces at E. With x_h = 0 at all times the held
accelerations vanish, so eq. 1 splits into

    M_ff x_f'' = r_f(x, x', u)                 (free motion)
    lambda_h   = M_hf x_f'' - r_h(x, x', u)    (partial inverse dynamics, Fig. 13)

where r = B u - V - C x' - K x - G + p - S is everything of eq. 1 but the inertia term and
lambda_h are the generalised constraint forces and moments the rig applies to the held
coordinates (N for ball_y, ball_z; N m for pitch, roll): what the rig must be built for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vib_twin.models.compiled import kernel
from vib_twin.models.errors import ModelError
from vib_twin.models.linear import FloatArray
from vib_twin.models.reflexion_joint import DOF_NAMES, N_DOF, ReflexionJointModel

FREE = (0, 3, 4)  # ball_x, slider_x, ball_yaw
HELD = (1, 2, 5, 6)  # ball_y, ball_z, ball_pitch, ball_roll
FREE_NAMES = tuple(DOF_NAMES[i] for i in FREE)
RigState = tuple[float, float, float, float, float, float]  # X, x_G, phi and their rates


class JointRig:
    """Free dynamics and constraint forces of the joint on the rig."""

    def __init__(self, model: ReflexionJointModel) -> None:
        self.model = model

    @staticmethod
    def embed(free_q: FloatArray, free_qd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Full coordinates and velocities with the held ones exactly zero."""
        fq = np.asarray(free_q, dtype=float)
        fqd = np.asarray(free_qd, dtype=float)
        if fq.shape != (3,) or fqd.shape != (3,):
            raise ModelError(
                f"free coordinates have shapes {fq.shape}, {fqd.shape}; expected (3,) each "
                f"for {FREE_NAMES}"
            )
        q = np.zeros(N_DOF)
        qd = np.zeros(N_DOF)
        q[list(FREE)] = fq
        qd[list(FREE)] = fqd
        return q, qd

    def load(self, q: FloatArray, qd: FloatArray, force_at_e: FloatArray) -> FloatArray:
        """r: the generalised forces of eq. 1 other than M x'' (contact law from the state)."""
        m = self.model
        r: FloatArray = -m.velocity_forces(q, qd) - m.damping @ qd - m.static_forces(q)
        r[3] -= m.contact_force(q, qd)
        r += m.input_matrix(q) @ np.asarray(force_at_e, dtype=float)
        return r

    def step_quantities(
        self, free_q: FloatArray, free_qd: FloatArray, force_at_e: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Free accelerations (3,) and constraint forces/moments (4,) at one instant."""
        q, qd = self.embed(free_q, free_qd)
        mass = self.model.mass_matrix(q)
        r = self.load(q, qd, force_at_e)
        f, h = list(FREE), list(HELD)
        acc: FloatArray = np.asarray(np.linalg.solve(mass[np.ix_(f, f)], r[f]), dtype=np.float64)
        constraint: FloatArray = mass[np.ix_(h, f)] @ acc - r[h]
        return acc, constraint


class RigDynamics:
    """The rig's free dynamics in closed form, for the live control loop.

    With Y = Z = theta = psi = 0 and their rates zero, eq. 1 reduces (derivation in the
    module docstring of ``vib_twin.models.joint_rig`` and checked against the general
    7-DOF route of :class:`JointRig` in the tests) to, with c, s = cos, sin of phi:

        M_ff = [[m1 + m2, m1 c, -m1 x_G s], [m1 c, m1, 0], [-m1 x_G s, 0, m1 x_G^2 + I_Ty]]
        V_f  = m1 [-2 x_G' phi' s - x_G phi'^2 c, -x_G phi'^2, 2 x_G x_G' phi']

    the seal acts on X only, the pressure on X and phi only (A51 = pi R^2 (1 - c)/2 at
    theta = 0, no 0/0 left), and the held coordinates need
    lambda_Y = (m1 + m2) g, lambda_theta = m1 g x_G, lambda_psi = 0 and a dynamic lambda_Z.
    Pure float arithmetic, compiled (``kernel``): the methods here and the RK4 substeps of
    :class:`RigIntegrator` run the same machine code, bit for bit the float operations of the
    Python version it replaced.
    """

    def __init__(self, model: ReflexionJointModel) -> None:
        p = model.parameters
        self.e = p.e
        self.weight = (p.slider_mass + p.ball_mass) * p.gravity
        self.slider_weight = p.slider_mass * p.gravity
        self.lo, self.hi = p.d + p.stroke_min, p.d + p.stroke_max
        p1, p2, p3 = p.back_pressure_1, p.back_pressure_2, p.internal_pressure
        r2, r3 = math.pi * p.ball_radius**2, p.ball_radius**3
        s2t2 = math.sin(p.seal_pitch_angle) ** 2
        kt = s2t2 * math.cos(p.seal_pitch_angle)
        kf = math.sin(p.seal_yaw_angle) ** 2 * math.cos(p.seal_yaw_angle)
        pbz_per_sin = (
            (p2 - p1) * math.cos(p.seal_yaw_angle) ** 2 + p3 * math.sin(p.seal_yaw_angle) ** 2
        ) * r2
        # n_zpx - n_xpz = (moment numerators at theta = 0) / (s c)
        moment_per_sc = (p3 + p1 - p2) * (8.0 / 3.0) * r3 * kt + (p3 - p1 - p2) * (
            math.pi * r3 * kf
        )
        self.constants: FloatArray = np.array([  # what the kernels read, in the _M1.._CW layout
            p.slider_mass, p.ball_mass, p.slider_inertia_y + p.ball_inertia_y,
            float(model.stiffness[0, 0]), float(model.damping[0, 0]), p.e,
            r2, s2t2, math.sin(p.flat_face_angle) ** 2, math.cos(p.flat_face_angle) ** 2,
            p1, p2, p3, pbz_per_sin, moment_per_sc, p3 * p.slider_step_area,
            self.lo, self.hi, p.contact_stiffness, p.contact_damping,
        ])  # fmt: skip

    def contact_force(self, xg: float, xgd: float) -> float:
        """The push-only end-stop law of ``ReflexionJointModel.contact_force``."""
        return _contact_force(self.constants, xg, xgd)

    def accelerations(self, state: RigState, fx: float, fz: float) -> tuple[float, float, float]:
        """X'', x_G'', phi'' under the actuator forces F_X, F_Z at E (N)."""
        return _accelerations(self.constants, state, fx, fz)

    def constraint_forces(
        self, state: RigState, acc_xg: float, acc_phi: float, fz: float
    ) -> tuple[float, float, float, float]:
        """lambda for ball_y (N), ball_z (N), pitch (N m), roll (N m) given the free motion."""
        lam_z = _constraint_z(self.constants, state, acc_xg, acc_phi, fz)
        return self.weight, lam_z, self.slider_weight * state[1], 0.0


# Layout of RigDynamics.constants, the one argument that carries the model into the kernels.
_M1, _M2, _ITY, _KAX, _CAX, _E, _R2, _S2T2, _S2T1, _C2T1 = range(10)
_P1, _P2, _P3, _PBZ, _MOMENT, _STEP, _LO, _HI, _KW, _CW = range(10, 20)


@kernel
def _pressure_x_z(k: FloatArray, phi: float) -> tuple[float, float, float]:
    c, s = math.cos(phi), math.sin(phi)
    r2 = k[_R2]
    a51 = r2 * (1.0 - c) / 2.0
    a53 = r2 * (k[_S2T2] * c - k[_S2T1])
    a52 = r2 * k[_C2T1] - a51 - a53
    a61 = r2 * (1.0 - k[_S2T2] * c) - a51
    pbx = k[_P1] * (a51 - a61) + k[_P2] * (a52 - a51) + k[_P3] * a53
    return pbx, k[_PBZ] * s, k[_MOMENT] * s * c


@kernel
def _contact_force(k: FloatArray, xg: float, xgd: float) -> float:
    if xg > k[_HI]:
        return float(max(k[_KW] * (xg - k[_HI]) + k[_CW] * xgd, 0.0))
    if xg < k[_LO]:
        return float(min(k[_KW] * (xg - k[_LO]) + k[_CW] * xgd, 0.0))
    return 0.0


@kernel
def _accelerations(k: FloatArray, y: RigState, fx: float, fz: float) -> tuple[float, float, float]:
    x, xg, phi, xd, xgd, phid = y
    m1 = k[_M1]
    c, s = math.cos(phi), math.sin(phi)
    pbx, pbz, moment = _pressure_x_z(k, phi)
    step_force = k[_STEP]
    r0 = (
        m1 * (2.0 * xgd * phid * s + xg * phid * phid * c)
        - k[_CAX] * xd
        - k[_KAX] * x
        + pbx * c
        + pbz * s
        + step_force * c
        + fx
    )
    r1 = m1 * xg * phid * phid - _contact_force(k, xg, xgd) + step_force + c * fx - s * fz
    r2 = (
        -2.0 * m1 * xg * xgd * phid
        + (pbz * c - pbx * s) * x
        + moment
        - (xg + k[_E]) * (s * fx + c * fz)
    )
    # M_ff = [[a, b, f], [b, m1, 0], [f, 0, j]]: eliminate rows 2 and 3 into row 1
    a, b, f, j = m1 + k[_M2], m1 * c, -m1 * xg * s, m1 * xg * xg + k[_ITY]
    acc_x = (r0 - b * r1 / m1 - f * r2 / j) / (a - b * b / m1 - f * f / j)
    return acc_x, (r1 - b * acc_x) / m1, (r2 - f * acc_x) / j


@kernel
def _constraint_z(k: FloatArray, y: RigState, acc_xg: float, acc_phi: float, fz: float) -> float:
    _, xg, phi, _, xgd, phid = y
    m1 = k[_M1]
    c, s = math.cos(phi), math.sin(phi)
    pbx, pbz, _ = _pressure_x_z(k, phi)
    v_z = m1 * (-2.0 * xgd * phid * c + xg * phid * phid * s)
    p_z = -pbx * s + pbz * c - k[_STEP] * s
    return float(-m1 * s * acc_xg - m1 * xg * c * acc_phi + v_z - p_z - fz)


@kernel
def _rk4_period(
    k: FloatArray, y: RigState, fx: float, fz: float, h: float, substeps: int
) -> RigState:
    """``substeps`` classical RK4 steps of size h under the held forces (F_X, F_Z)."""
    x, xg, ph, xd, xgd, phd = y
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        a1 = _accelerations(k, (x, xg, ph, xd, xgd, phd), fx, fz)
        b0, b1, b2 = x + h2 * xd, xg + h2 * xgd, ph + h2 * phd
        bd0, bd1, bd2 = xd + h2 * a1[0], xgd + h2 * a1[1], phd + h2 * a1[2]
        a2 = _accelerations(k, (b0, b1, b2, bd0, bd1, bd2), fx, fz)
        c0, c1, c2 = x + h2 * bd0, xg + h2 * bd1, ph + h2 * bd2
        cd0, cd1, cd2 = xd + h2 * a2[0], xgd + h2 * a2[1], phd + h2 * a2[2]
        a3 = _accelerations(k, (c0, c1, c2, cd0, cd1, cd2), fx, fz)
        e0, e1, e2 = x + h * cd0, xg + h * cd1, ph + h * cd2
        ed0, ed1, ed2 = xd + h * a3[0], xgd + h * a3[1], phd + h * a3[2]
        a4 = _accelerations(k, (e0, e1, e2, ed0, ed1, ed2), fx, fz)
        x += h6 * (xd + 2.0 * bd0 + 2.0 * cd0 + ed0)
        xg += h6 * (xgd + 2.0 * bd1 + 2.0 * cd1 + ed1)
        ph += h6 * (phd + 2.0 * bd2 + 2.0 * cd2 + ed2)
        xd += h6 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
        xgd += h6 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
        phd += h6 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2])
    return x, xg, ph, xd, xgd, phd


class RigIntegrator:
    """Classical RK4 over one control period in ``substeps`` equal steps, force held (ZOH).

    Why explicit with substeps: the resting end-stop contact has real eigenvalues down to
    ~ -2.4e5 1/s on the rig, so RK4 needs steps below 2.78 / 2.4e5 = 1.2e-5 s; at 1e-4 s
    control periods that is 10 substeps (compiled, ``kernel``). Deterministic: a fixed
    sequence of IEEE operations without fast-math, so
    one period per call (the live node) and a whole run (offline) give the same bits.
    """

    def __init__(self, dynamics: RigDynamics, period: float, substeps: int) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ModelError(f"control period = {period!r} s; it must be > 0")
        if substeps < 1:
            raise ModelError(f"substeps = {substeps!r}; need at least 1")
        self.dynamics = dynamics
        self.period = period
        self.substeps = substeps
        self.step = period / substeps

    def advance(self, state: RigState, fx: float, fz: float) -> RigState:
        """The state one control period later under the forces F_X, F_Z (N) at E."""
        return _rk4_period(self.dynamics.constants, state, fx, fz, self.step, self.substeps)


@dataclass(frozen=True)
class RigOutputs:
    """What the rig reports at one instant: the 7 coordinates and rates (held ones exactly
    zero), the constraint forces/moments of the held DOFs and the free accelerations."""

    position: tuple[float, ...]
    velocity: tuple[float, ...]
    constraint: tuple[float, float, float, float]  # ball_y (N), ball_z (N), pitch, roll (N m)


class RigSimulation:
    """The joint on the rig, stepped one control period at a time under a held command.

    The live ``joint_rig_sim`` node and ``vib-twin simulate`` both drive this object, so the
    same commands give the same numbers bit for bit.
    """

    def __init__(
        self, model: ReflexionJointModel, period: float, substeps: int, initial: RigState
    ) -> None:
        self.dynamics = RigDynamics(model)
        self.integrator = RigIntegrator(self.dynamics, period, substeps)
        if len(initial) != 6 or not all(math.isfinite(v) for v in initial):
            raise ModelError(f"initial rig state {initial!r}: need 6 finite values")
        self.state: RigState = tuple(float(v) for v in initial)  # type: ignore[assignment]
        self.step_index = 0
        # Load (or compile) the kernels now, not inside a lockstep loop's first period.
        self.integrator.advance(self.state, 0.0, 0.0)
        self.dynamics.constraint_forces(self.state, 0.0, 0.0, 0.0)

    def actuator_state(self) -> tuple[float, float, float, float]:
        """X_E, Z_E, X_E', Z_E' (eq. 3 with theta = 0): what the actuator sensors measure."""
        x, xg, ph, xd, xgd, phd = self.state
        reach = xg + self.dynamics.e
        c, s = math.cos(ph), math.sin(ph)
        return (
            x + reach * c,
            -reach * s,
            xd + xgd * c - reach * s * phd,
            -xgd * s - reach * c * phd,
        )

    def outputs(self, fx: float, fz: float) -> RigOutputs:
        """Coordinates now and the constraint forces while the command (F_X, F_Z) acts."""
        x, xg, ph, xd, xgd, phd = self.state
        _, acc_xg, acc_ph = self.dynamics.accelerations(self.state, fx, fz)
        return RigOutputs(
            position=(x, 0.0, 0.0, xg, ph, 0.0, 0.0),
            velocity=(xd, 0.0, 0.0, xgd, phd, 0.0, 0.0),
            constraint=self.dynamics.constraint_forces(self.state, acc_xg, acc_ph, fz),
        )

    def advance(self, fx: float, fz: float) -> None:
        """Integrate one control period holding (F_X, F_Z); refuses non-finite commands."""
        if not (math.isfinite(fx) and math.isfinite(fz)):
            raise ModelError(f"non-finite command F_X = {fx!r} N, F_Z = {fz!r} N refused")
        self.state = self.integrator.advance(self.state, fx, fz)
        self.step_index += 1

    def diverged(self, max_yaw: float, max_ball_x: float) -> str:
        """Why the state is no longer a test ('' while it is): non-finite or out of range."""
        x, xg, ph = self.state[:3]
        if not all(math.isfinite(v) for v in self.state):
            return (
                f"non-finite state {self.state!r}: a command beyond any actuator, or an RK4 "
                f"step control_period / substeps = {self.integrator.step:g} s too coarse for "
                "the joint's stiffest mode (contact_stiffness, contact_damping, seal_modulus, "
                "seal_height, seal_thickness against the masses and inertias), or a PD "
                "(proportional_gain, derivative_gain) too strong for control_period: raise "
                "substeps, or lower control_period or the gains"
            )
        if abs(ph) > max_yaw:
            return f"yaw {ph:.4g} rad beyond max_yaw = {max_yaw:g} rad"
        if abs(x) > max_ball_x:
            return f"ball_x {x:.4g} m beyond max_ball_x = {max_ball_x:g} m"
        lo, hi = self.dynamics.lo, self.dynamics.hi
        margin = 0.01 * (hi - lo)
        if not lo - margin <= xg <= hi + margin:
            return f"slider_x {xg:.4g} m through an end stop ({lo:g}..{hi:g} m)"
        return ""
