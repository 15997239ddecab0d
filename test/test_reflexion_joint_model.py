"""Reflexion joint twin (seed 002): physics checks of the 7-DOF model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import EPS, assert_within

from vib_twin.models.errors import ModelError
from vib_twin.models.reflexion_joint import (
    BAR,
    MM_PER_M,
    ReflexionJointModel,
    ReflexionJointParameters,
    _kinematics,
    paper_parameters,
)

PAPER_X_EQ = 0.24 / MM_PER_M
PAPER_BALL_HZ = 975.0
PAPER_PITCH_HZ = 3.8


@pytest.fixture(scope="module")
def model() -> ReflexionJointModel:
    return ReflexionJointModel(paper_parameters())


def config(xg: float, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, xg, phi, theta, psi])


# -- (1) free response -----------------------------------------------------------------------


def test_equilibrium_matches_paper(model: ReflexionJointModel) -> None:
    p = model.parameters
    q = model.equilibrium()
    assert q[0] == pytest.approx(PAPER_X_EQ, rel=0.15)
    # Gravity pitches the nose down and the slider rests on the outer stop (seed: 221 mm).
    assert q[5] < 0
    assert q[3] > p.d + p.stroke_max
    assert q[3] - (p.d + p.stroke_max) < 1e-9
    residual = model.static_forces(q)
    residual[3] += model.contact_force(q, np.zeros(7))
    assert np.max(np.abs(residual)) < 1e-3


def test_modes_at_equilibrium(model: ReflexionJointModel) -> None:
    modes = model.modes()
    ball_x = [m for m in modes if m.dominant == "ball_x"]
    assert len(ball_x) == 1
    assert ball_x[0].frequency_hz == pytest.approx(PAPER_BALL_HZ, rel=0.15)
    assert 0.002 < ball_x[0].damping_ratio < 0.02  # seal loss factor 0.01 -> zeta ~ 0.005
    pitch = [m for m in modes if m.dominant == "ball_pitch" and m.frequency_hz < 100]
    assert len(pitch) == 1
    assert pitch[0].frequency_hz == pytest.approx(PAPER_PITCH_HZ, rel=0.15)
    assert abs(pitch[0].damping_ratio) < 1e-3  # no seal damping acts on rotation


def test_free_response(model: ReflexionJointModel) -> None:
    p = model.parameters
    x0 = np.zeros(14)
    x0[3] = p.d
    t_end = 0.15
    t = np.linspace(0.0, t_end, 15001)
    res = model.simulate((0.0, t_end), x0, method="DOP853", t_eval=t)
    x = res.state[:, 0]
    late = t > t_end - 0.02
    # The ball X settles to its equilibrium (the pitch mode moves it very little).
    assert np.mean(x[late]) == pytest.approx(PAPER_X_EQ, rel=0.15)
    assert np.mean(x[late]) == pytest.approx(model.equilibrium()[0], rel=0.05)
    # ~975 Hz vibration in X over the first 40 ms (FFT, Hann window).
    early = t < 0.04
    xe = x[early] - np.mean(x[early])
    spec = np.abs(np.fft.rfft(xe * np.hanning(xe.size), n=8 * xe.size))
    freq = np.fft.rfftfreq(8 * xe.size, d=t[1] - t[0])
    assert freq[np.argmax(spec)] == pytest.approx(PAPER_BALL_HZ, rel=0.15)
    # ... which the seal damping removes early.
    amp_start = np.ptp(x[t < 0.01])
    amp_end = np.ptp(x[late])
    assert amp_end < 0.15 * amp_start
    # Meanwhile gravity pitches the nose down and the slider slides out onto the outer stop
    # (seed: x_G settles at 221 mm); the stiff stop holds it to micrometres.
    assert np.max(res.state[:, 3]) > p.d + p.stroke_max
    assert np.max(res.state[:, 3]) < p.d + p.stroke_max + 1e-5


def test_pitch_mode_barely_decays(model: ReflexionJointModel) -> None:
    """Linear check of the 3.8 Hz mode: released from a pitch offset, it keeps ringing."""
    q_eq = model.equilibrium()
    m, c, k = model.linearize(q_eq, contact=True)
    mode = min(
        (md for md in model.modes(contact=True) if md.dominant == "ball_pitch"),
        key=lambda md: md.frequency_hz,
    )
    period = 1.0 / mode.frequency_hz
    # After 5 periods a mode with zeta < 1e-3 keeps > 97 % of its amplitude.
    assert np.exp(-mode.damping_ratio * 2 * np.pi * 5) > 0.97
    assert mode.frequency_hz == pytest.approx(PAPER_PITCH_HZ, rel=0.15)
    assert period > 0.2
    # Coupled motion: pitch with the vertical (Y) motion of point E, i.e. (x_G + e) theta.
    assert mode.shape["ball_pitch"] == pytest.approx(1.0)
    assert np.all(np.isfinite(k)) and np.all(np.isfinite(c)) and np.all(np.isfinite(m))


# -- (2) pressure terms at zero tilt ---------------------------------------------------------


def _a51_printed(p: ReflexionJointParameters, phi: float, theta: float, *, misprint: bool) -> float:
    """A51 with the printed arcsines; misprint=True uses s(beta1)/2 as printed."""
    r = p.ball_radius
    rho = np.sqrt(1 - np.cos(theta) ** 2 * np.cos(phi) ** 2)
    alpha1 = np.arcsin(np.sin(theta) / rho)
    beta1 = np.arcsin(np.cos(phi) * np.sin(theta) / rho)
    b_term = np.sin(beta1) / 2 if misprint else np.sin(2 * beta1) / 2
    return float(
        -(r**2)
        / 2
        * (
            np.cos(phi) * (np.pi / 2 - alpha1 - np.sin(2 * alpha1) / 2)
            + np.cos(theta) * (beta1 + b_term)
        )
        + np.pi * r**2 / 4 * (3 - np.cos(phi) - np.cos(theta))
    )


def test_pressure_terms_continuous_at_zero_tilt(model: ReflexionJointModel) -> None:
    p = model.parameters
    limit = model.pressure_forces(config(p.d))
    assert np.all(np.isfinite(limit))
    # Limit at zero tilt: only the axial force, pi R^2 [(P2 - P1) c^2 th2 + P3 (s^2 th2 - s^2 th1)].
    r2 = np.pi * p.ball_radius**2
    t1, t2 = p.flat_face_angle, p.seal_pitch_angle
    pbx0 = r2 * (
        (p.back_pressure_2 - p.back_pressure_1) * np.cos(t2) ** 2
        + p.internal_pressure * (np.sin(t2) ** 2 - np.sin(t1) ** 2)
    )
    assert limit[0] == pytest.approx(pbx0, rel=1e-12)
    assert np.all(limit[1:] == 0.0)
    for angle in (1e-9, 1e-6, 1e-4):
        for direction in np.linspace(0.0, 2 * np.pi, 9):
            phi, theta = angle * np.cos(direction), angle * np.sin(direction)
            a51, _, _ = model.pressure_areas(phi, theta)
            assert abs(a51) <= 2 * p.ball_radius**2 * angle**2 + 1e-16
            value = model.pressure_forces(config(p.d, phi, theta))
            assert np.all(np.isfinite(value))
            # Forces and moments grow at most linearly with the tilt (~2e6 N/rad here).
            assert np.max(np.abs(value - limit)) <= 5e6 * angle + 1e-9 * pbx0


def test_a51_correction_and_atan2_form(model: ReflexionJointModel) -> None:
    p = model.parameters
    # Away from zero, the 0/0-free form equals the printed arcsines (with s(2 beta1)).
    for phi, theta in ((0.1, 0.2), (-0.15, 0.05), (0.2, -0.1), (0.01, 0.3)):
        a51, _, _ = model.pressure_areas(phi, theta)
        assert a51 == pytest.approx(_a51_printed(p, phi, theta, misprint=False), abs=1e-12)
    # As printed (s(beta1)/2), A51 has no limit at zero tilt: it depends on the direction.
    along_theta = _a51_printed(p, 0.0 + 1e-12, 1e-6, misprint=True)
    along_phi = _a51_printed(p, 1e-6, 1e-12, misprint=True)
    assert abs(along_theta - along_phi) > 1e-3 * p.ball_radius**2


def _moment_numerators_printed(
    p: ReflexionJointParameters, phi: float, theta: float
) -> tuple[float, float, float, float]:
    """The printed long forms of P_Bx y_px, P_Bx z_px, P_By x_py, P_Bz x_pz.

    Valid for 0 < theta, phi < theta2 (the printed beta = asin sqrt(1 - s gamma1) needs
    gamma1 >= 0).
    """
    r = p.ball_radius
    p1, p2, p3 = p.back_pressure_1, p.back_pressure_2, p.internal_pressure
    t1, t2 = p.flat_face_angle, p.seal_pitch_angle
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    rho = np.sqrt(1 - ct**2 * cf**2)
    k8 = 8 / 3 * r**3 * np.sin(t2) ** 2 * np.cos(t2)
    y_c = -r * ct * sf / rho
    y1 = (
        -(r**3) / 3 * st**2
        - cf / 3 * np.sqrt((r**2 - y_c**2) ** 3)
        + np.sqrt((r**2 * ct**2 - y_c**2) ** 3) / (3 * ct)
    )
    y3 = k8 * st * ct * cf
    y2 = -(y1 + y3)
    y2p = -y1
    y1p = k8 * st * ct * cf - y2p
    n_ypx = p1 * y1 + p2 * y2 + p3 * y3 - p1 * y1p - p2 * y2p
    z_c = -r * cf * st / rho
    z1 = (
        -(r**3) / 3 * sf**2
        - ct / 3 * np.sqrt((r**2 - z_c**2) ** 3)
        + np.sqrt((r**2 * cf**2 - z_c**2) ** 3) / (3 * cf)
    )
    z3 = k8 * sf * cf * ct
    z2 = -(z1 + z3)
    z2p = -z1
    z1p = -k8 * sf * cf * ct - z2p
    n_zpx = p1 * z1 + p2 * z2 + p3 * z3 - p1 * z1p - p2 * z2p

    def n_x(angle: float) -> float:
        s_a, c_a = np.sin(angle), np.cos(angle)
        alpha = np.arccos(np.cos(t2) / c_a)
        gamma1 = np.arcsin(np.tan(angle) / np.tan(t2))
        beta = np.arcsin(np.sqrt(1 - np.sin(gamma1)))
        c23 = 2 * r**3 / 3
        s_hat = c23 * (
            np.sin(t2) ** 3 * s_a**2 * np.cos(gamma1) ** 3
            + 0.75
            * np.sin(t2)
            * np.cos(t2)
            * (
                np.sin(t2) * s_a * c_a * (2 * beta + np.sin(2 * beta))
                - 4 * np.cos(t2) * s_a**2 * np.sin(beta)
            )
        )
        q = 1.5 * np.pi * np.sin(t2) ** 2 * np.cos(t2) * s_a * c_a
        s3a = np.sin(alpha) ** 3
        x1 = s_hat + c23 * (c_a**2 - s3a - q)
        x2 = -s_hat + c23 * (s3a - c_a**2)
        x3 = s_hat + c23 * (-s3a + np.sin(t1) ** 3)
        x1p = s_hat + c23 * (-s3a + c_a**2)
        x2p = -x1
        x3p = s_hat + c23 * (np.sin(t1) ** 3 - s3a - q)
        return float(p1 * x1 + p2 * x2 + p3 * x3 - p1 * x1p - p2 * x2p - p3 * x3p)

    # x_pz: x_py with P_By -> -P_Bz and theta -> phi, so P_Bz x_pz = -(numerator at phi).
    return float(n_ypx), float(n_zpx), n_x(theta), -n_x(phi)


def test_moment_closed_forms_equal_printed_long_forms(model: ReflexionJointModel) -> None:
    for phi, theta in ((0.1, 0.2), (0.3, 0.05), (0.01, 0.4), (0.2, 0.2)):
        closed = model._moment_numerators(phi, theta)
        printed = _moment_numerators_printed(model.parameters, phi, theta)
        np.testing.assert_allclose(closed, printed, rtol=1e-9, atol=1e-6)


# -- (3) restoring moments (Figs. 5-6) -------------------------------------------------------


def test_restoring_moments_oppose_angle(model: ReflexionJointModel) -> None:
    p = model.parameters
    zero = model.pressure_forces(config(p.d))
    assert zero[4] == 0.0 and zero[5] == 0.0
    angles = np.radians(np.linspace(-10.0, 10.0, 21))
    for a in angles[angles != 0]:
        yaw = model.pressure_forces(config(p.d, phi=a))[4]
        pitch = model.pressure_forces(config(p.d, theta=a))[5]
        assert yaw * a < 0
        assert pitch * a < 0
        # Axisymmetric seals (theta2 = phi2): same restoring moment in yaw and pitch.
        assert yaw == pytest.approx(pitch, rel=1e-9)
    # Over the 2-D range of Figs. 5-6 too (yaw moment vs yaw at any pitch, and vice versa).
    for phi in angles[angles != 0]:
        for theta in angles:
            f = model.pressure_forces(config(p.d, phi, theta))
            assert f[4] * phi < 0
            g = model.pressure_forces(config(p.d, theta, phi))
            assert g[5] * phi < 0
    # The stiffness is a few kN m/rad (the pitch mode at ~3.8 Hz), not the 1e6 N scale.
    k_pitch = -model.pressure_forces(config(p.d, theta=1e-4))[5] / 1e-4
    assert 3e3 < k_pitch < 3e4


# -- (4) end stops ---------------------------------------------------------------------------


def test_contact_entry_and_exit(model: ReflexionJointModel) -> None:
    p = model.parameters
    lo, hi = p.d + p.stroke_min, p.d + p.stroke_max
    for xg in np.linspace(lo + 1e-9, hi - 1e-9, 25):
        for v in (-2.0, 0.0, 2.0):
            assert model.contact_force(config(xg), np.array([0, 0, 0, v, 0, 0, 0.0])) == 0.0
    rest = np.zeros(7)
    for eta in (1e-9, 1e-6, 1e-4):
        # Left-hand side s4 > 0: the stop pushes the slider back (towards -x_G).
        assert model.contact_force(config(hi + eta), rest) == pytest.approx(
            p.contact_stiffness * eta
        )
        assert model.contact_force(config(lo - eta), rest) == pytest.approx(
            -p.contact_stiffness * eta
        )
    # Damping resists further penetration ...
    into = np.array([0, 0, 0, 0.1, 0, 0, 0.0])
    assert model.contact_force(config(hi + 1e-6), into) > p.contact_stiffness * 1e-6
    # ... but the stop never pulls on a slider that leaves it.
    assert model.contact_force(config(hi + 1e-9), -into) == 0.0
    assert model.contact_force(config(lo - 1e-9), into) == 0.0


def test_impact_on_stop_rebounds(model: ReflexionJointModel) -> None:
    """The slider hitting the outer stop is stopped within micrometres and sent back."""
    p = dataclasses.replace(
        model.parameters, back_pressure_1=0.0, back_pressure_2=0.0, internal_pressure=0.0
    )
    m = ReflexionJointModel(dataclasses.replace(p, gravity=0.0))
    x0 = np.zeros(14)
    x0[3] = p.d + p.stroke_max - 1e-4
    x0[7 + 3] = 0.1  # 0.1 m/s towards the stop
    res = m.simulate((0.0, 3e-3), x0, method="Radau", rtol=1e-6, split_at_contact=False)
    penetration = res.state[:, 3] - (p.d + p.stroke_max)
    assert 0 < np.max(penetration) < 2e-6
    assert res.state[-1, 3] < p.d + p.stroke_max  # left the stop again
    assert res.state[-1, 7 + 3] < 0  # moving away
    # Overdamped stop (c_w > 2 sqrt(k_w m)): the slider leaves far slower than it came.
    assert -res.state[-1, 7 + 3] < 0.5 * 0.1
    # Event-located entry/exit (hybrid contact) gives the same rebound as the plain law.
    split = m.simulate((0.0, 3e-3), x0, method="Radau", rtol=1e-6, split_at_contact=True)
    assert split.state[-1, 7 + 3] == pytest.approx(res.state[-1, 7 + 3], rel=1e-3)
    assert split.state[-1, 3] == pytest.approx(res.state[-1, 3], abs=1e-8)


# -- (5) mass matrix -------------------------------------------------------------------------


def printed_mass_matrix(p: ReflexionJointParameters, q: np.ndarray) -> np.ndarray:
    """Appendix M(x) as printed."""
    xg, phi, th = q[3], q[4], q[5]
    m1, mt = p.slider_mass, p.slider_mass + p.ball_mass
    itx = p.slider_inertia_x + p.ball_inertia_x
    ity = p.slider_inertia_y + p.ball_inertia_y
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    m = np.zeros((7, 7))
    m[0, :] = [mt, 0, 0, m1 * ct * cf, -m1 * sf * ct * xg, -m1 * st * cf * xg, 0]
    m[1, 1:] = [mt, 0, m1 * st, 0, m1 * ct * xg, 0]
    m[2, 2:] = [mt, -m1 * ct * sf, -m1 * cf * ct * xg, m1 * st * sf * xg, 0]
    m[3, 3:] = [m1, 0, 0, 0]
    m[4, 4:] = [m1 * xg**2 * ct**2 + itx * st**2 + ity * ct**2, 0, itx * st]
    m[5, 5:] = [m1 * xg**2 + ity, 0]
    m[6, 6] = itx
    return np.triu(m) + np.triu(m, 1).T


def test_mass_matrix_spd_and_equal_to_appendix(model: ReflexionJointModel) -> None:
    p = model.parameters
    rng = np.random.default_rng(2)
    for _ in range(200):
        q = np.array(
            [
                *rng.uniform(-1e-3, 1e-3, 3),
                rng.uniform(p.d + p.stroke_min, p.d + p.stroke_max),
                *rng.uniform(-0.2, 0.2, 2),
                rng.uniform(-np.pi, np.pi),
            ]
        )
        m = model.mass_matrix(q)
        # M = m1 Jv^T Jv + Jw^T I Jw + m_ball: 3-term dot products (3 EPS / 2 of the sum of
        # their terms' magnitudes), scaled, summed: within 3 EPS of those magnitudes; M and
        # M^T may take the terms in other orders (twice that); the printed forms round each
        # term ~4 times and add 3 (3 EPS more)
        kin = _kinematics(q)
        inertia = np.diag(model._inertia_body)
        terms = p.slider_mass * np.abs(kin.jv).T @ np.abs(kin.jv)
        terms += np.abs(kin.jw).T @ (inertia[:, None] * np.abs(kin.jw))
        terms[:3, :3] += p.ball_mass * np.eye(3)
        assert_within(m, m.T, 6 * EPS * terms, "M - M^T")
        assert np.min(np.linalg.eigvalsh(m)) > 0
        assert_within(m, printed_mass_matrix(p, q), 6 * EPS * terms, "M - printed M")


# -- (6) energy ------------------------------------------------------------------------------


def test_velocity_terms_are_lagrangian(model: ReflexionJointModel) -> None:
    """V = M' x' - 1/2 d(x'^T M x')/dx, checked by finite differences."""
    rng = np.random.default_rng(3)
    q = np.array([1e-4, -2e-4, 3e-4, 0.2, 0.1, -0.15, 0.7])
    qd = rng.normal(size=7) * np.array([0.01, 0.01, 0.01, 0.5, 1.0, 1.0, 3.0])
    h = 1e-6
    mdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
    grad = np.zeros(7)
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = h
        grad[j] = (qd @ model.mass_matrix(q + dq) @ qd - qd @ model.mass_matrix(q - dq) @ qd) / (
            2 * h
        )
    expected = mdot @ qd - 0.5 * grad
    np.testing.assert_allclose(model.velocity_forces(q, qd), expected, rtol=1e-6, atol=1e-6)


def test_energy_conserved_without_dissipation_and_pressure() -> None:
    p = dataclasses.replace(
        paper_parameters(),
        back_pressure_1=0.0,
        back_pressure_2=0.0,
        internal_pressure=0.0,
        loss_factor=0.0,
        contact_stiffness=0.0,
        contact_damping=0.0,
    )
    m = ReflexionJointModel(p)
    x0 = np.zeros(14)
    x0[:7] = [1e-5, -2e-5, 1e-5, p.d, 0.05, 0.03, 0.0]
    x0[7:] = [1e-3, 0.0, -1e-3, 0.05, 0.2, -0.3, 2.0]
    # Short run: with no pressure nothing holds the pitch, and the yaw-pitch-roll angles are
    # singular at theta = +-90 deg.
    res = m.simulate((0.0, 0.02), x0, method="DOP853", rtol=1e-11, atol=np.full(14, 1e-14))
    energies = np.array([m.energy(s) for s in res.state[:: max(1, len(res.time) // 50)]])
    scale = abs(energies[0]) + 0.5 * x0[7:] @ m.mass_matrix(x0[:7]) @ x0[7:]
    assert np.max(np.abs(energies - energies[0])) < 1e-7 * scale
    # The same run with seal damping on loses energy.
    md = ReflexionJointModel(dataclasses.replace(p, loss_factor=0.01))
    rd = md.simulate((0.0, 0.02), x0, method="DOP853", rtol=1e-9)
    assert md.energy(rd.state[-1]) < md.energy(x0) - 1e-3 * scale


# -- parameters ------------------------------------------------------------------------------


def test_paper_parameters_are_si() -> None:
    p = paper_parameters()
    assert p.ball_radius == pytest.approx(0.18)
    assert p.internal_pressure == pytest.approx(200 * BAR) == pytest.approx(2e7)
    assert p.slider_inertia_y == pytest.approx(6.42)
    assert p.slider_step_area == 0.0  # pressure-balanced slider (d2 = d3)
    assert p.seal_stiffness_per_length == pytest.approx(1.1 * 2e11 * (2.2 / 5) ** 3 / 4)
    zeta_design = p.loss_factor / 2
    assert zeta_design == pytest.approx(0.005)


@pytest.mark.parametrize(
    ("name", "value"),
    [("ball_radius", 0.0), ("loss_factor", -0.1), ("stroke_max", -1e-3), ("seal_pitch_angle", 2.0)],
)
def test_invalid_parameters_named(name: str, value: float) -> None:
    with pytest.raises(ModelError, match=name):
        dataclasses.replace(paper_parameters(), **{name: value})
