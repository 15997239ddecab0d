"""The whole-history (modal) solution of the exact discrete model equals stepping it."""

from __future__ import annotations

import numpy as np
from conftest import assert_same_numbers, modal_rounding

from vib_twin.models.linear import ModalRecursion, discretize_base_excited


def _chain(masses: list[float], springs: list[float], dampers: list[float]) -> tuple:
    """A chain of masses on springs/dampers, the first tied to the moving base."""
    n = len(masses)
    k = np.zeros((n, n))
    c = np.zeros((n, n))
    for i, (ki, ci) in enumerate(zip(springs, dampers, strict=True)):
        k[i, i] += ki
        c[i, i] += ci
        if i > 0:
            k[i - 1, i - 1] += ki
            k[i - 1, i] -= ki
            k[i, i - 1] -= ki
            c[i - 1, i - 1] += ci
            c[i - 1, i] -= ci
            c[i, i - 1] -= ci
    base_k = np.zeros((n, 1))
    base_c = np.zeros((n, 1))
    base_k[0, 0], base_c[0, 0] = springs[0], dampers[0]
    return np.diag(masses), c, k, base_c, base_k


def _base_history(n: int, dt: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    q = 0.01 * np.sin(2 * np.pi * 3.0 * t)[:, None] + 1e-3 * rng.standard_normal((n, 1))
    return q, np.gradient(q[:, 0], dt)[:, None]


def _stepped(system, x0: np.ndarray, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    states = system.run_stepwise(x0, q)
    return np.hstack(system.outputs(states, q, qdot))


def test_modal_history_equals_stepping_light_and_overdamped_modes() -> None:
    # a light mode (zeta ~ 0.02) and a heavily overdamped one (real eigenvalues)
    system = discretize_base_excited(*_chain([10.0, 1.0], [4e4, 1e3], [20.0, 400.0]), 1e-3)
    recursion = ModalRecursion.of(system.phi, system.gamma_0, system.gamma_1)
    assert recursion is not None
    assert np.any(recursion.eigenvalues.imag == 0.0), "expected a real (overdamped) pair"
    q, qdot = _base_history(20_000, 1e-3, seed=1)
    x0 = np.array([0.002, -0.001, 0.05, 0.0])
    # stepping and the modal recursion differ by rounding only, up to a bound from phi's
    # eigenvectors and the slowest mode's memory: checked per output, against its own scale
    rounding = modal_rounding(system, q.shape[0])
    by_steps = system.outputs(system.run_stepwise(x0, q), q, qdot)
    by_modes = system.response(x0, q, qdot)
    for name, modal, stepped in zip(("z", "z'", "z''"), by_modes, by_steps, strict=True):
        assert_same_numbers(modal, stepped, f"2-DOF chain {name}", rounding=rounding)
    for modal, exact in zip(by_modes, system.outputs(x0, q[0], qdot[0]), strict=True):
        np.testing.assert_array_equal(modal[0], exact)  # the history starts at x0 exactly


def test_defective_system_falls_back_to_stepping() -> None:
    # critically damped single oscillator: phi has a double eigenvalue with one eigenvector
    m, k = 2.0, 800.0
    system = discretize_base_excited(*_chain([m], [k], [2 * np.sqrt(k * m)]), 1e-3)
    assert ModalRecursion.of(system.phi, system.gamma_0, system.gamma_1) is None
    q, qdot = _base_history(500, 1e-3, seed=2)
    got = np.hstack(system.response(np.zeros(2), q, qdot))
    np.testing.assert_array_equal(got, _stepped(system, np.zeros(2), q, qdot))


def test_modal_history_keeps_the_free_decay_rate() -> None:
    # an independent route: free decay of one mode follows exp(-zeta w t) exactly
    m, k, zeta = 1.0, (2 * np.pi * 5.0) ** 2, 0.01
    c = 2 * zeta * np.sqrt(k * m)
    system = discretize_base_excited(*_chain([m], [k], [c]), 1e-3)
    n = 4001
    z, _, _ = system.response(np.array([1e-3, 0.0]), np.zeros((n, 1)), np.zeros((n, 1)))
    t = np.arange(n) * 1e-3
    wn = np.sqrt(k / m)
    wd = wn * np.sqrt(1 - zeta**2)
    exact = 1e-3 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    # phi from expm is the exact one but for rounding (its backward error is ~EPS), so the
    # computed history is the exact free decay to the same modal bound
    assert_same_numbers(z[:, 0], exact, "free decay", rounding=modal_rounding(system, n))
