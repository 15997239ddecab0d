"""Compiled right-hand side and integrator of the pipe-joint model (seed 002, eq. 1).

The same equations as the numpy methods of ``ReflexionJointModel`` (models/reflexion_joint.py),
written out in scalars for ``kernel`` (tested against them at 1e-12 on random states): M from
the appendix's closed form, V, G, K, C, p, the contact and B u, then M x'' = r by Cholesky (M is
SPD). Contact codes: 0 open, +1/-1 closed on the outer/inner stop (unclipped spring-damper),
STATE_LAW the clipped law from the state (``contact_mode=None`` of ``accelerations``). The model
reaches the kernels as one float64 vector (``kernel_constants``), so this module needs the
model module only for its type names; the model imports this one.

Default ``simulate(method="compiled")``: Hairer's DOP853 (scipy's coefficients and step
control) in machine code (``kernel``), rtol 1e-10, steps ending on the output grid, every stop
entry/exit located by regula falsi on the step length to 1e-12 of the step and the integration
restarted in the new contact mode. The scalar right-hand side costs a small fraction of the
numpy one, so an explicit method's extra steps on the stiff resting contact (eigenvalues to
~ -2.3e5 1/s bound DOP853's steps by stability) cost far less than an implicit one's Jacobians
in Python. After the first impact the runs are chaotic (rattling on the stop is sensitive to
every earlier error; Radau and a tight reference differ there by percents of the peaks):
compare such runs by statistics (contact pulse rates, force levels), not sample by sample.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vib_twin.models.compiled import kernel
from vib_twin.models.errors import ModelError
from vib_twin.models.linear import FloatArray

if TYPE_CHECKING:
    from vib_twin.models.reflexion_joint import HarmonicForce, ReflexionJointModel

FIRST_STEP = 1e-6  # s: the fastest dynamics (~1 kHz ball, ~40 kHz contact) need micro-steps

STATE_LAW = 2
_C_M1, _C_MT, _C_ITX, _C_ITY, _C_KAX, _C_KRAD, _C_CAX, _C_CRAD, _C_G, _C_R = range(10)
_C_P1, _C_P2, _C_P3, _C_S2T2, _C_S2T1, _C_C2T1, _C_PBY, _C_PBZ, _C_NYPX, _C_NZPX = range(10, 20)
_C_NXPY, _C_NXPZ, _C_AS, _C_E, _C_LO, _C_HI, _C_KW, _C_CW, _C_M2 = range(20, 29)
_N_CONSTANTS = 29


# What the kernels know of the force at E: amplitude (6,), omega (rad/s), whether it acts.
Drive = tuple[FloatArray, float, bool]


def force_arguments(force: HarmonicForce | None) -> Drive:
    """The kernels' drive of a harmonic force at E (None: no force)."""
    if force is None:
        return np.zeros(6), 0.0, False
    return np.array(force.amplitude, dtype=np.float64), force.omega, True


def kernel_constants(model: ReflexionJointModel) -> FloatArray:
    """The model as the one float64 vector the kernels read (layout: the _C_* indices)."""
    p = model.parameters
    r = p.ball_radius
    r2, r3 = np.pi * r**2, r**3
    p1, p2, p3 = p.back_pressure_1, p.back_pressure_2, p.internal_pressure
    t2, f2 = p.seal_pitch_angle, p.seal_yaw_angle
    kt = np.sin(t2) ** 2 * np.cos(t2)
    kf = np.sin(f2) ** 2 * np.cos(f2)
    c = np.zeros(_N_CONSTANTS)
    c[_C_M1], c[_C_M2], c[_C_MT] = p.slider_mass, p.ball_mass, p.slider_mass + p.ball_mass
    c[_C_ITX] = p.slider_inertia_x + p.ball_inertia_x
    c[_C_ITY] = p.slider_inertia_y + p.ball_inertia_y
    c[_C_KAX], c[_C_KRAD] = model.stiffness[0, 0], model.stiffness[1, 1]
    c[_C_CAX], c[_C_CRAD] = model.damping[0, 0], model.damping[1, 1]
    c[_C_G], c[_C_R] = p.gravity, r
    c[_C_P1], c[_C_P2], c[_C_P3] = p1, p2, p3
    c[_C_S2T2] = np.sin(t2) ** 2
    c[_C_S2T1], c[_C_C2T1] = np.sin(p.flat_face_angle) ** 2, np.cos(p.flat_face_angle) ** 2
    c[_C_PBY] = ((p1 - p2) * np.cos(t2) ** 2 - p3 * np.sin(t2) ** 2) * r2
    c[_C_PBZ] = ((p2 - p1) * np.cos(f2) ** 2 + p3 * np.sin(f2) ** 2) * r2
    c[_C_NYPX] = (p3 - p1 - p2) * 8 / 3 * r3 * kt
    c[_C_NZPX] = (p3 + p1 - p2) * 8 / 3 * r3 * kt
    c[_C_NXPY] = (p3 - p1 - p2) * np.pi * r3 * kt
    c[_C_NXPZ] = -(p3 - p1 - p2) * np.pi * r3 * kf
    c[_C_AS], c[_C_E] = p.slider_step_area, p.e
    c[_C_LO], c[_C_HI] = p.d + p.stroke_min, p.d + p.stroke_max
    c[_C_KW], c[_C_CW] = p.contact_stiffness, p.contact_damping
    return c


@functools.cache
def _dop853_tables() -> tuple[FloatArray, FloatArray]:
    """(14, 12) tableau (A rows 0-11, B row 12, C row 13) and (2, 13) error rows (E5, E3)
    of Hairer's DOP853, the values scipy's DOP853 uses (built on the first compiled run:
    scipy.integrate is not imported for every twin's start-up)."""
    from scipy.integrate._ivp import dop853_coefficients as d

    tableau = np.zeros((14, 12))
    tableau[:12] = d.A[:12, :12]
    tableau[12] = d.B
    tableau[13] = d.C[:12]
    return tableau, np.array([d.E5, d.E3], dtype=np.float64)


@kernel
def _stop_push(k: FloatArray, y: FloatArray, side: int) -> float:
    """k_w eta + c_w eta' of the stop on ``side`` (+1 outer, -1 inner), eta > 0 inside."""
    level = k[_C_HI] if side > 0 else k[_C_LO]
    return float(k[_C_KW] * (side * (y[3] - level)) + k[_C_CW] * (side * y[10]))


@kernel
def _stop_switch(k: FloatArray, y: FloatArray, side: int) -> float:
    """> 0 exactly when the stop on ``side`` pushes under the clipped law (eta > 0 and a
    positive push): min(k eta, push), continuous, so its zeros are the entries and exits."""
    level = k[_C_HI] if side > 0 else k[_C_LO]
    gap = max(k[_C_KW], 1.0) * (side * (y[3] - level))
    return float(min(gap, _stop_push(k, y, side)))


@kernel
def _joint_derivative(
    k: FloatArray,
    t: float,
    y: FloatArray,
    drive: Drive,
    mode: int,
    m: FloatArray,
    dydt: FloatArray,
) -> None:
    """dydt = [x', x''] of eq. 1 at state y (14), contact ``mode``, the force/moment at E
    amplitude sin(omega t) if the ``drive`` acts. ``m`` is 7x7 work space."""
    x, yy, z, xg, phi, th, psi = y[0], y[1], y[2], y[3], y[4], y[5], y[6]
    xd, yd, zd, xgd, phid, thd, psid = y[7], y[8], y[9], y[10], y[11], y[12], y[13]
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
    cp, sp = math.cos(psi), math.sin(psi)
    m1, mt, itx, ity = k[_C_M1], k[_C_MT], k[_C_ITX], k[_C_ITY]
    # -- M (appendix), upper triangle into m[i, j] of the 7x7 work matrix
    m[0, 0], m[0, 1], m[0, 2] = mt, 0.0, 0.0
    m[0, 3], m[0, 4], m[0, 5], m[0, 6] = m1 * ct * cf, -m1 * sf * ct * xg, -m1 * st * cf * xg, 0.0
    m[1, 1], m[1, 2], m[1, 3], m[1, 4], m[1, 5], m[1, 6] = mt, 0.0, m1 * st, 0.0, m1 * ct * xg, 0.0
    m[2, 2], m[2, 3] = mt, -m1 * ct * sf
    m[2, 4], m[2, 5], m[2, 6] = -m1 * cf * ct * xg, m1 * st * sf * xg, 0.0
    m[3, 3], m[3, 4], m[3, 5], m[3, 6] = m1, 0.0, 0.0, 0.0
    m[4, 4] = m1 * xg * xg * ct * ct + itx * st * st + ity * ct * ct
    m[4, 5], m[4, 6] = 0.0, itx * st
    m[5, 5], m[5, 6], m[6, 6] = m1 * xg * xg + ity, 0.0, itx
    # -- V: m1 Jv^T a_quad + Jw^T (I_T Jw' x' + w x I_T w)
    ud0, ud1, ud2 = -ct * sf * phid - st * cf * thd, ct * thd, -ct * cf * phid + st * sf * thd
    pp, pt, tt = phid * phid, 2.0 * phid * thd, thd * thd
    aq0 = 2.0 * xgd * ud0 + xg * (-ct * cf * pp + st * sf * pt - ct * cf * tt)
    aq1 = 2.0 * xgd * ud1 + xg * (-st * tt)
    aq2 = 2.0 * xgd * ud2 + xg * (ct * sf * pp + st * cf * pt + ct * sf * tt)
    w0, w1, w2 = st * phid + psid, ct * cp * phid + sp * thd, -ct * sp * phid + cp * thd
    j0 = phid * ct * thd
    j1 = phid * (-st * thd * cp - ct * sp * psid) + thd * cp * psid
    j2 = phid * (st * thd * sp - ct * cp * psid) - thd * sp * psid
    b0 = itx * j0 + (w1 * ity * w2 - w2 * ity * w1)
    b1 = ity * j1 + (w2 * itx * w0 - w0 * ity * w2)
    b2 = ity * j2 + (w0 * ity * w1 - w1 * itx * w0)
    v0, v1, v2 = m1 * aq0, m1 * aq1, m1 * aq2
    v3 = m1 * (ct * cf * aq0 + st * aq1 - ct * sf * aq2)
    v4 = m1 * xg * (-ct * sf * aq0 - ct * cf * aq2) + st * b0 + ct * cp * b1 - ct * sp * b2
    v5 = m1 * xg * (-st * cf * aq0 + ct * aq1 + st * sf * aq2) + sp * b1 + cp * b2
    v6 = b0
    # -- p(x): pressures (A51 in the 0/0-free atan2 form, moment numerators closed)
    r = k[_C_R]
    r2 = np.pi * r * r
    asf = abs(sf)
    alpha1 = math.atan2(st, ct * asf)
    beta1 = math.atan2(cf * st, asf)
    a51 = -(r * r) / 2 * (
        cf * (np.pi / 2 - alpha1 - math.sin(2 * alpha1) / 2)
        + ct * (beta1 + math.sin(2 * beta1) / 2)
    ) + r2 / 4 * (3 - cf - ct)
    a53 = r2 * (k[_C_S2T2] * ct * cf - k[_C_S2T1])
    a52 = r2 * k[_C_C2T1] - a51 - a53
    a61 = r2 * (1 - k[_C_S2T2] * ct * cf) - a51
    pbx = k[_C_P1] * (a51 - a61) + k[_C_P2] * (a52 - a51) + k[_C_P3] * a53
    pby, pbz = k[_C_PBY] * st, k[_C_PBZ] * sf
    n_ypx, n_zpx = k[_C_NYPX] * st * ct * cf, k[_C_NZPX] * sf * cf * ct
    n_xpy, n_xpz = k[_C_NXPY] * st * ct, k[_C_NXPZ] * sf * cf
    step = k[_C_P3] * k[_C_AS]
    q0 = pbx * ct * cf + pby * (-st * cf * cp + sp * sf) + pbz * (sp * st * cf + cp * sf)
    q0 += step * ct * cf
    q1 = pbx * st + pby * cp * ct - pbz * sp * ct + step * st
    q2 = -pbx * ct * sf + pby * (st * sf * cp + sp * cf) + pbz * (-sp * st * sf + cp * cf)
    q2 -= step * ct * sf
    q4 = (
        pbx * (-ct * sf * x - ct * cf * z)
        + n_zpx * cp * ct
        + n_ypx * sp * ct
        + pby * ((st * sf * cp + ct * sp) * x + (cp * st * cf - sp * sf) * z)
        - n_xpy * sp * ct
        + pbz * ((-st * sf * sp + cf * cp) * x - (sp * st * cf + cp * sf) * z)
        - n_xpz * cp * ct
    )
    q5 = (
        pbx * (-st * cf * x + ct * yy + st * sf * z)
        + n_zpx * sp
        - n_ypx * cp
        + pby * (-ct * cf * cp * x - st * cp * yy + ct * sf * cp * z)
        + n_xpy * cp
        + pbz * (sp * ct * cf * x + sp * st * yy - sp * ct * sf * z)
        - n_xpz * sp
    )
    q6 = pby * ((st * cf * sp + cp * sf) * x - sp * ct * yy + (-sp * st * sf + cp * cf) * z)
    q6 += pbz * ((st * cf * cp - sp * sf) * x - cp * ct * yy - (cp * st * sf + sp * cf) * z)
    # -- r = p - V - C x' - K x - G - S + B u
    g = k[_C_G]
    r_ = dydt[7:]
    r_[0] = q0 - v0 - k[_C_CAX] * xd - k[_C_KAX] * x
    r_[1] = q1 - v1 - k[_C_CRAD] * yd - k[_C_KRAD] * yy - mt * g
    r_[2] = q2 - v2 - k[_C_CRAD] * zd - k[_C_KRAD] * z
    r_[3] = step - v3 - m1 * g * st
    r_[4] = q4 - v4
    r_[5] = q5 - v5 - m1 * g * xg * ct
    r_[6] = q6 - v6
    if mode == STATE_LAW:
        if xg > k[_C_HI]:
            r_[3] -= max(k[_C_KW] * (xg - k[_C_HI]) + k[_C_CW] * xgd, 0.0)
        elif xg < k[_C_LO]:
            r_[3] -= min(k[_C_KW] * (xg - k[_C_LO]) + k[_C_CW] * xgd, 0.0)
    elif mode != 0:
        r_[3] -= mode * _stop_push(k, y, mode)
    amplitude, omega, forced = drive
    if forced:
        sn = math.sin(omega * t)
        u0, u1, u2 = amplitude[0] * sn, amplitude[1] * sn, amplitude[2] * sn
        u3, u4, u5 = amplitude[3] * sn, amplitude[4] * sn, amplitude[5] * sn
        le = xg + k[_C_E]
        r_[0] += u0
        r_[1] += u1
        r_[2] += u2
        r_[3] += ct * cf * u0 + st * u1 - ct * sf * u2
        r_[4] += -le * ct * sf * u0 - le * ct * cf * u2 + u4
        r_[5] += -le * st * cf * u0 + le * ct * u1 + le * st * sf * u2 + sf * u3 + cf * u5
        r_[6] += ct * cf * u3 + st * u4 - ct * sf * u5
    # -- M x'' = r: Cholesky M = L L^T, L below the diagonal of m and 1 / L_jj on it (7
    # divisions, not 49: they dominate the cost), then the two triangular substitutions
    for j in range(7):
        s = m[j, j]
        for i in range(j):
            s -= m[j, i] * m[j, i]
        inv = 1.0 / math.sqrt(s)
        m[j, j] = inv
        for i in range(j + 1, 7):
            s = m[j, i]
            for l_ in range(j):
                s -= m[i, l_] * m[j, l_]
            m[i, j] = s * inv
    for i in range(7):
        s = r_[i]
        for l_ in range(i):
            s -= m[i, l_] * r_[l_]
        r_[i] = s * m[i, i]
    for i in range(6, -1, -1):
        s = r_[i]
        for l_ in range(i + 1, 7):
            s -= m[l_, i] * r_[l_]
        r_[i] = s * m[i, i]
    dydt[:7] = y[7:]


@kernel
def _contact_mode(k: FloatArray, y: FloatArray) -> int:
    """The hybrid mode the state is in: +1/-1 while that stop pushes, else 0."""
    for side in (1, -1):
        if _stop_switch(k, y, side) > 0.0:
            return side
    return 0


@kernel
def _dop853_step(
    k: FloatArray,
    t: float,
    y: FloatArray,
    h: float,
    drive: Drive,
    mode: int,
    tableau: FloatArray,
    stages: FloatArray,
    m: FloatArray,
    y_new: FloatArray,
    final: bool,
) -> None:
    """y_new = one DOP853 step of size h from (t, y), stages[0] = f(t, y) given; with
    ``final`` also stages[12] = f(t + h, y_new) (for the error estimate and the next step).
    ``tableau`` rows 0-11: A, row 12: B, row 13: C (Hairer's 8(5,3) pair, scipy's values)."""
    tmp = stages[13]
    for s in range(1, 12):
        for i in range(14):
            acc = 0.0
            for j in range(s):
                acc += tableau[s, j] * stages[j, i]
            tmp[i] = y[i] + h * acc
        _joint_derivative(k, t + tableau[13, s] * h, tmp, drive, mode, m, stages[s])
    for i in range(14):
        acc = 0.0
        for j in range(12):
            acc += tableau[12, j] * stages[j, i]
        y_new[i] = y[i] + h * acc
    if final:
        _joint_derivative(k, t + h, y_new, drive, mode, m, stages[12])


@kernel
def _dop853_error(
    stages: FloatArray,
    errors: FloatArray,
    y: FloatArray,
    y_new: FloatArray,
    h: float,
    rtol: float,
    atol: FloatArray,
) -> float:
    """scipy's DOP853 error norm (5th- and 3rd-order estimates, ``errors`` rows E5, E3)."""
    e5_2, e3_2 = 0.0, 0.0
    for i in range(14):
        scale = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
        e5, e3 = 0.0, 0.0
        for j in range(13):
            e5 += stages[j, i] * errors[0, j]
            e3 += stages[j, i] * errors[1, j]
        e5_2 += (e5 / scale) ** 2
        e3_2 += (e3 / scale) ** 2
    if e5_2 == 0.0 and e3_2 == 0.0:
        return 0.0
    return float(abs(h) * e5_2 / math.sqrt((e5_2 + 0.01 * e3_2) * 14))


@kernel
def _switch_side(k: FloatArray, y: FloatArray, mode: int) -> int:
    """The stop whose switching function left ``mode``'s sign at y (0: none)."""
    if mode == 0:
        if _stop_switch(k, y, 1) > 0.0:
            return 1
        if _stop_switch(k, y, -1) > 0.0:
            return -1
        return 0
    return mode if _stop_switch(k, y, mode) <= 0.0 else 0


# _integrate status codes
_DONE, _CHATTER, _NOT_FINITE, _STEP_TOO_SMALL = 0, 1, 2, 3
MAX_SWITCHES_PER_OUTPUT = 100
SWITCH_LOG = 10_000  # stop entries/exits kept in SimulationResult.switch_log
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0  # scipy's step control


@kernel
def _integrate(
    k: FloatArray,
    y0: FloatArray,
    t0: float,
    dt_out: float,
    drive: Drive,
    hybrid: bool,
    rtol: float,
    atol: FloatArray,
    first_step: float,
    max_step: float,
    tableau: FloatArray,
    errors: FloatArray,
    out: FloatArray,
    log: FloatArray,
    counts: NDArray[np.int64],
) -> tuple[int, int]:
    """Adaptive DOP853 with scipy's step control; out[i] = the state at t0 + i dt_out (steps
    end on these times, no interpolation).

    ``hybrid``: each stop entry/exit (a sign change of ``_stop_switch`` over an accepted
    step) is located by Illinois regula falsi on the length of the step taken in the old mode
    (a smooth function of it, down to 1e-12 of the step), the mode switched there and the
    integration restarted in the new mode, so no step straddles the kink or the damper's
    force jump at impact. Otherwise the clipped law is integrated as is.
    Returns (status, last output row); counts = [RHS calls, accepted, rejected, switches].
    """
    n_out = out.shape[0] - 1
    y = y0.copy()
    trial = np.empty(14)
    best = np.empty(14)
    f = np.empty(14)
    stages = np.zeros((14, 14))
    m = np.zeros((7, 7))
    exponent = -1.0 / 8.0
    mode = _contact_mode(k, y) if hybrid else STATE_LAW
    _joint_derivative(k, t0, y, drive, mode, m, f)
    counts[0] += 1
    out[0] = y
    t = t0
    h = first_step
    rejected = False
    for i in range(n_out):
        target = t0 + (i + 1) * dt_out
        switched_here = 0
        while t < target:
            remaining = target - t
            if remaining <= 1e-12 * dt_out:  # a rounding sliver after a located switch
                t = target
                break
            step = min(h, max_step)
            landing = step >= remaining
            if landing:
                step = remaining
            elif 2.0 * step > remaining:
                step = 0.5 * remaining  # two equal steps rather than one and a sliver
            if step < 1e-15 * max(abs(t), 1e-3):
                return _STEP_TOO_SMALL, i
            stages[0] = f
            _dop853_step(k, t, y, step, drive, mode, tableau, stages, m, trial, True)
            counts[0] += 12
            error = _dop853_error(stages, errors, y, trial, step, rtol, atol)
            if not error < 1.0:  # also NaN: shrink
                factor = _MIN_FACTOR
                if error == error:
                    factor = max(_MIN_FACTOR, _SAFETY * error**exponent)
                h = step * factor
                rejected = True
                counts[2] += 1
                continue
            counts[1] += 1
            factor = _MAX_FACTOR if error == 0.0 else min(_MAX_FACTOR, _SAFETY * error**exponent)
            if rejected:
                factor = min(1.0, factor)
            rejected = False
            h = max(h, step * factor) if landing else step * factor
            side = _switch_side(k, trial, mode) if hybrid else 0
            if side == 0:
                y[:] = trial
                f[:] = stages[12]
                t = target if landing else t + step
                continue
            # locate the switch: bracket [a, b] of the step length, g(a) on the old side
            entering = mode == 0
            a, b = 0.0, step
            ga, gb = _stop_switch(k, y, side), _stop_switch(k, trial, side)
            best[:] = trial
            f0 = stages[0].copy()
            kept = 0
            for _ in range(200):
                if b - a <= 1e-12 * step:
                    break
                s = b - gb * (b - a) / (gb - ga)
                if not a < s < b:
                    s = 0.5 * (a + b)
                stages[0] = f0
                _dop853_step(k, t, y, s, drive, mode, tableau, stages, m, trial, False)
                counts[0] += 11
                gs = _stop_switch(k, trial, side)
                if (gs > 0.0) == entering:  # on the new side: s is the new b
                    b, gb = s, gs
                    best[:] = trial
                    if kept == -1:
                        ga *= 0.5
                    kept = -1
                else:
                    a, ga = s, gs
                    if kept == 1:
                        gb *= 0.5
                    kept = 1
            y[:] = best
            t = target if landing and b == step else t + b
            mode = side if entering else 0
            _joint_derivative(k, t, y, drive, mode, m, f)
            counts[0] += 1
            if counts[3] < log.shape[0]:
                log[counts[3], 0], log[counts[3], 1] = t, mode
            counts[3] += 1
            switched_here += 1
            if switched_here > MAX_SWITCHES_PER_OUTPUT:
                return _CHATTER, i
        out[i + 1] = y
        for v in y:
            if not math.isfinite(v):
                return _NOT_FINITE, i + 1
    return _DONE, n_out


@kernel
def derivative_of(
    k: FloatArray,
    t: float,
    y: FloatArray,
    drive: Drive,
    mode: int,
) -> FloatArray:
    """A new array d/dt [x, x'] (the kernel route of ``rhs``, callable from Python)."""
    dydt = np.empty(14)
    m = np.empty((7, 7))
    _joint_derivative(k, t, y, drive, mode, m, dydt)
    return dydt


@dataclass(frozen=True)
class SimulationResult:
    time: FloatArray  # (N,)
    state: FloatArray  # (N, 14): [x, x']
    rhs_evaluations: int
    method: str
    contact_switches: int = 0  # stop entries and exits located (hybrid contact)
    switch_log: FloatArray | None = None  # (time s, new contact mode) of each (<= 10000)
    steps: tuple[int, int] = (0, 0)  # accepted, rejected (method "compiled")


def integrate_on_grid(
    constants: FloatArray,
    x0: FloatArray,
    times: FloatArray,
    force: HarmonicForce | None,
    hybrid: bool,
    rtol: float,
    atol: FloatArray,
    max_step: float,
) -> SimulationResult:
    """``_integrate`` from state x0 over the uniform grid ``times`` (two or more, checked by
    the caller); a failed run raises ModelError naming the last time reached."""
    n = times.size - 1
    out = np.empty((n + 1, 14))
    log = np.zeros((SWITCH_LOG, 2))
    counts = np.zeros(4, dtype=np.int64)
    status, last = _integrate(
        constants,
        x0,
        float(times[0]),
        float(times[-1] - times[0]) / n,
        force_arguments(force),
        hybrid,
        float(rtol),
        np.broadcast_to(np.asarray(atol, dtype=np.float64), (14,)).copy(),
        FIRST_STEP,
        float(max_step),
        *_dop853_tables(),
        out,
        log,
        counts,
    )
    if status != _DONE:
        why = {
            _CHATTER: f"the stop switched more than {MAX_SWITCHES_PER_OUTPUT} times in "
            "one output period (contact chatter)",
            _NOT_FINITE: "the state became non-finite",
            _STEP_TOO_SMALL: "the step size collapsed",
        }[status]
        raise ModelError(
            f"method 'compiled' failed after t = {float(times[last]):.6g} s: {why}; the joint "
            "is too stiff or unstable to integrate: check contact_stiffness, contact_damping, "
            "seal_modulus, seal_height, seal_thickness and the pressures against the masses "
            "and inertias"
        )
    switches = int(counts[3])
    return SimulationResult(
        time=times,
        state=out,
        rhs_evaluations=int(counts[0]),
        method="compiled",
        contact_switches=switches,
        switch_log=log[: min(switches, SWITCH_LOG)],
        steps=(int(counts[1]), int(counts[2])),
    )
