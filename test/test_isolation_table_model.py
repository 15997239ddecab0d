"""The isolation-table model against seed 001's own equations and limit cases."""

from __future__ import annotations

import numpy as np
import pytest

from vib_twin.models.errors import ModelError
from vib_twin.models.isolation_table import (
    STANDARD_GRAVITY,
    IsolationTableModel,
    IsolationTableParameters,
    Isolator,
    MovingMass,
    box_inertia,
)

G = STANDARD_GRAVITY
K_AIR, C_AIR = 5.7e5, 5.7e3  # seed Tables 1 and 2, per spring, both directions


def table(
    masses: tuple[MovingMass, ...] = (),
    preload: bool = True,
    k: float = K_AIR,
    c: float = C_AIR,
    half_length: float = 1.0,
    half_width: float = 0.5,
    depth: float = 0.15,
) -> IsolationTableParameters:
    isolators = tuple(
        Isolator(sx * half_length, sy * half_width, -depth, k, c, k, c)
        for sx in (1, -1)
        for sy in (1, -1)
    )
    return IsolationTableParameters(
        4400.0, box_inertia(4400.0, 2.0, 1.0, 0.3), isolators, masses, preload_stiffness=preload
    )


def single_axis(q: float, qd: float, qdd: float):  # type: ignore[no-untyped-def]
    def stage(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = np.asarray(t).size
        return np.full((n, 1), q), np.full((n, 1), qd), np.full((n, 1), qdd)

    return stage


def test_linearisation_reproduces_seed_eq14_3dof_matrices() -> None:
    """Planar reduction: paper (x, y vertical, theta) = our (X, Z, -pitch).

    Eq. 14 as printed, with the one misprint corrected: K23 = m q'' (printed m q')."""
    m, h, q, qd, qdd = 400.0, 0.17, 0.3, 0.25, -1.1
    big_m, hs, length = 4400.0, 0.15, 1.0
    inertia = box_inertia(big_m, 2.0, 1.0, 0.3)
    params = table((MovingMass("m", m, h, "stage_x"),), preload=False)
    model = IsolationTableModel(params, ("stage_x",))
    mm, cc, kk, ff = model.matrices(model.mass_motion(single_axis(q, qd, qdd), np.zeros(1)))
    idx = [0, 2, 4]
    t = np.diag([1.0, 1.0, -1.0])
    got_m = t @ mm[0][np.ix_(idx, idx)] @ t
    got_c = t @ cc[0][np.ix_(idx, idx)] @ t
    got_k = t @ kk[0][np.ix_(idx, idx)] @ t
    got_f = t @ ff[0][idx] - np.array([0.0, -big_m * G, 0.0])  # eq. 14 leaves out M g
    i_paper = inertia[1]
    # the paper's two springs (one per side of the plane) are our four, two per side
    kb, cb = 2 * K_AIR, 2 * C_AIR
    paper_m = np.array(
        [
            [big_m + m, 0, -m * h],
            [0, big_m + m, m * q],
            [-m * h, m * q, i_paper + m * h**2 + m * q**2],
        ]
    )
    paper_c = np.array(
        [
            [2 * cb, 0, 2 * cb * hs],
            [0, 2 * cb, 2 * m * qd],
            [2 * cb * hs, 0, 2 * cb * (length**2 + hs**2) + 2 * m * q * qd],
        ]
    )
    paper_k = np.array(
        [
            [2 * kb, 0, 2 * kb * hs],
            [0, 2 * kb, m * qdd],
            [2 * kb * hs, 0, 2 * kb * (length**2 + hs**2) - m * G * h],
        ]
    )
    paper_f = np.array([-m * qdd, -m * G, m * h * qdd - m * G * q])
    np.testing.assert_allclose(got_m, paper_m, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got_c, paper_c, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got_k, paper_k, rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(got_f, paper_f, rtol=1e-12, atol=1e-9)
    # and the printed K23 = m q' is indeed not what the derivation gives
    assert got_k[1, 2] != pytest.approx(m * qd)


def test_matrices_symmetric_once_the_masses_stop_time_variant_while_moving() -> None:
    masses = (
        MovingMass("x_carriage", 400.0, 0.35, "stage_x"),
        MovingMass("y_carriage", 40.0, 0.5, "stage_x", "stage_y"),
    )
    model = IsolationTableModel(table(masses), ("stage_x", "stage_y"))
    m, c, k = model.stopped_matrices(np.array([0.7, 0.3]))
    for a in (m, c, k):
        np.testing.assert_allclose(a, a.T, atol=1e-9 * np.abs(a).max())

    def moving(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = np.asarray(t).size
        return (
            np.tile([0.2, -0.1], (n, 1)),
            np.tile([0.2, 0.083], (n, 1)),
            np.tile([0.5, 0.5], (n, 1)),
        )

    _, c2, k2, _ = model.matrices(model.mass_motion(moving, np.zeros(1)))
    assert np.abs(c2[0] - c2[0].T).max() > 1.0  # Coriolis terms
    assert np.abs(k2[0] - k2[0].T).max() > 1.0  # inertial-load terms
    # without the isolator preload term the stopped K is not symmetric: gravity of an
    # offset mass couples yaw into roll/pitch one way only
    k3 = IsolationTableModel(table(masses, preload=False), ("stage_x", "stage_y"))
    _, _, k_np = k3.stopped_matrices(np.array([0.7, 0.3]))
    assert np.abs(k_np - k_np.T).max() == pytest.approx(440.0 * G * 0.7, rel=0.05)


def test_empty_table_modes_are_the_spring_mass_values() -> None:
    model = IsolationTableModel(table(), ())
    modes = {m.dominant: m.frequency_hz for m in model.modes(np.zeros(0))}
    assert modes["table_z"] == pytest.approx(np.sqrt(4 * K_AIR / 4400.0) / (2 * np.pi), rel=1e-9)
    iz = box_inertia(4400.0, 2.0, 1.0, 0.3)[2]
    assert modes["table_yaw"] == pytest.approx(
        np.sqrt(4 * K_AIR * (1.0**2 + 0.5**2) / iz) / (2 * np.pi), rel=1e-9
    )


def test_inverted_pendulum_effect_of_the_preload() -> None:
    # Isolators at the CG plane (depth 0) with no moving mass: no preload effect. Lowering
    # them by h softens roll by W h (weights above the isolator plane).
    flat = IsolationTableModel(table(depth=1e-12), ())
    low = IsolationTableModel(table(depth=0.15), ())
    _, _, k_flat = flat.stopped_matrices(np.zeros(0))
    _, _, k_low = low.stopped_matrices(np.zeros(0))
    horizontal = 4 * K_AIR * 0.15**2
    assert k_low[3, 3] - k_flat[3, 3] == pytest.approx(horizontal - 4400.0 * G * 0.15, rel=1e-9)


def test_static_equilibrium_carries_the_weight_and_tilts_toward_the_mass() -> None:
    masses = (MovingMass("m", 400.0, 0.17, "stage_x"),)
    model = IsolationTableModel(table(masses), ("stage_x",))
    motion = model.mass_motion(single_axis(0.7, 0.0, 0.0), np.zeros(1))
    x0 = model.static_equilibrium(motion)
    assert x0[2] == pytest.approx(-4800.0 * G / (4 * K_AIR), rel=1e-3)
    assert x0[4] > 0  # pitch positive lowers +x, where the mass is
    # moment balance: vertical spring moment = mass weight moment (x = 0.7 m)
    k_pitch = 4 * K_AIR * 1.0**2
    assert k_pitch * x0[4] == pytest.approx(400.0 * G * 0.7, rel=0.02)


def test_transmissibility_is_one_at_low_frequency_and_isolates_above() -> None:
    model = IsolationTableModel(table(), ())
    tr = model.transmissibility(np.array([0.01, 3.45, 30.0]), np.zeros(0))
    assert abs(tr[0, 2, 2]) == pytest.approx(1.0, rel=1e-3)
    assert abs(tr[1, 2, 2]) > 3.0  # resonance, zeta ~ 0.11
    assert abs(tr[2, 2, 2]) < 0.1  # isolation well above resonance


def test_rk4_converges_at_fourth_order() -> None:
    masses = (MovingMass("m", 400.0, 0.17, "stage_x"),)
    model = IsolationTableModel(table(masses), ("stage_x",))

    def sine(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t)[:, None]
        return (
            0.7 * np.sin(2 * t - np.pi / 2),
            1.4 * np.cos(2 * t - np.pi / 2),
            -2.8 * np.sin(2 * t - np.pi / 2),
        )

    ref = model.simulate(sine, 0.25e-3, 4.0)
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        r = model.simulate(sine, dt, 4.0)
        stride = int(round(dt / 0.25e-3))
        errors.append(np.abs(r.position - ref.position[::stride]).max())
    assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.3)
    assert errors[1] / errors[2] == pytest.approx(16.0, rel=0.3)
    peak = np.abs(ref.position[:, :3]).max()
    assert errors[2] < 1e-6 * peak  # 1 ms is far inside any micrometre band


def test_rk4_stays_fourth_order_over_the_knots_of_a_stage_profile() -> None:
    # A piecewise-cubic move (acceleration jumps at its knots), knots on and off the grid:
    # without splitting the steps at the knots RK4 falls to first order.
    masses = (MovingMass("m", 400.0, 0.17, "stage_x"),)
    model = IsolationTableModel(table(masses), ("stage_x",))
    knots = np.array([0.0, 0.1, 0.23456789, 0.4012345, 0.6])
    accel = np.array([3.0, -1.0, -2.5, 0.0])  # m/s^2 on each segment (constant: cubic pos.)
    x0 = np.zeros(knots.size)
    v0 = np.zeros(knots.size)
    for i, a in enumerate(accel):
        h = knots[i + 1] - knots[i]
        v0[i + 1] = v0[i] + a * h
        x0[i + 1] = x0[i] + v0[i] * h + 0.5 * a * h**2

    def profile(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, accel.size - 1)
        i = np.where(t >= knots[-1], accel.size, i)
        a = np.append(accel, 0.0)[i]
        tau = t - knots[np.minimum(i, knots.size - 1)]
        x = x0[i] + v0[i] * tau + 0.5 * a * tau**2
        v = v0[i] + a * tau
        return x[:, None], v[:, None], a[:, None]

    def errors(breaks: np.ndarray | None) -> list[float]:
        ref = model.simulate(profile, 0.125e-3, 1.0, breaks).position
        out = []
        for dt in (2e-3, 1e-3, 0.5e-3):
            stride = int(round(dt / 0.125e-3))
            out.append(float(np.abs(model.simulate(profile, dt, 1.0, breaks).position
                                    - ref[::stride]).max()))  # fmt: skip
        return out

    split = errors(knots)
    assert split[0] / split[1] == pytest.approx(16.0, rel=0.35)
    assert split[1] / split[2] == pytest.approx(16.0, rel=0.35)
    plain = errors(None)
    assert plain[1] / plain[2] < 4.0  # what the splitting fixes: low order
    assert split[2] < 1e-3 * plain[2]


def test_unknown_joint_and_bad_values_are_refused() -> None:
    with pytest.raises(ModelError, match="stage_z"):
        IsolationTableModel(table((MovingMass("m", 1.0, 0.1, "stage_z"),)), ("stage_x",))
    with pytest.raises(ModelError, match="table_mass"):
        IsolationTableParameters(-1.0, (1.0, 1.0, 1.0), table().isolators)
    with pytest.raises(ModelError, match="triangle"):
        IsolationTableParameters(1.0, (1.0, 1.0, 5.0), table().isolators)
