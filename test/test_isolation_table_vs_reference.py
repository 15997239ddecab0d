"""Our linear 6-DOF model against the independent nonlinear finite-rotation reference."""

from __future__ import annotations

import functools

import numpy as np
from isolation_reference import simulate_reference
from test_isolation_table_model import table

from vib_twin.models.isolation_table import IsolationTableModel, MovingMass


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def compare(model_pos: np.ndarray, ref: dict, label: str) -> None:
    """Within 1 % r.m.s. of the response, translations and rotations judged apart."""
    ref_pos = np.column_stack([ref["position"], ref["rotation"]])
    for group in (slice(0, 3), slice(3, 6)):
        scale = max(rms(ref_pos[:, i]) for i in range(group.start, group.stop))
        for i in range(group.start, group.stop):
            error = rms(model_pos[:, i] - ref_pos[:, i])
            assert error < 0.01 * scale, f"{label} dof {i}: {error:.3g} vs scale {scale:.3g}"


def test_single_mass_sine_matches_nonlinear_reference() -> None:
    """Seed Table 1 (the ADAMS check): 400 kg at 0.17 m, x = 0.7 sin(2t - pi/2)."""
    m, h = 400.0, 0.17

    def d(t: float) -> np.ndarray:
        return np.array([0.7 * np.sin(2 * t - np.pi / 2), 0.05, h])

    def dd(t: float) -> np.ndarray:
        return np.array([1.4 * np.cos(2 * t - np.pi / 2), 0.0, 0.0])

    def ddd(t: float) -> np.ndarray:
        return np.array([-2.8 * np.sin(2 * t - np.pi / 2), 0.0, 0.0])

    t_eval = np.arange(0.0, 6.0 + 1e-9, 0.01)
    ref = simulate_reference(None, [(m, d, dd, ddd)], t_eval)

    masses = (MovingMass("carriage", m, h, "stage_x", None, 0.0, 0.05),)
    model = IsolationTableModel(table(masses), ("stage_x",))

    def stage(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t)[:, None]
        return (
            0.7 * np.sin(2 * t - np.pi / 2),
            1.4 * np.cos(2 * t - np.pi / 2),
            -2.8 * np.sin(2 * t - np.pi / 2),
        )

    response = model.simulate(stage, 1e-3, 6.0)
    compare(response.position[::10], ref, "single_mass_sine")
    # the equilibria agree too (relative to the unstretched springs)
    np.testing.assert_allclose(
        response.equilibrium[:3], ref["equilibrium"]["position"], rtol=1e-3, atol=1e-9
    )


def test_lcd_inspection_diagonal_matches_nonlinear_reference() -> None:
    """Seed Table 2 through the twin's own configuration, against the reference."""
    from vib_twin.systems import get_system, load_values
    from vib_twin.systems.isolation_table import IsolationTableTwin

    system = get_system("isolation_table")
    twin = IsolationTableTwin(load_values(system, None, {"scenario": "lcd_inspection_diagonal"}))
    trajectory = twin.planned_trajectory()
    sim = twin.simulation(trajectory)
    pos = sim.run()[0]

    @functools.lru_cache(maxsize=16)  # six calls per right-hand side, one evaluation
    def joint(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, qd, qdd = trajectory.evaluate(np.array([t]))
        return q[0], qd[0], qdd[0]

    # the prescribed stage motion is the input (Table 2); masses as the paper places them
    masses = [
        (
            400.0,
            lambda t: np.array([joint(t)[0][0], 0.0, 0.35]),
            lambda t: np.array([joint(t)[1][0], 0.0, 0.0]),
            lambda t: np.array([joint(t)[2][0], 0.0, 0.0]),
        ),
        (
            40.0,
            lambda t: np.array([joint(t)[0][0], joint(t)[0][1], 0.5]),
            lambda t: np.array([joint(t)[1][0], joint(t)[1][1], 0.0]),
            lambda t: np.array([joint(t)[2][0], joint(t)[2][1], 0.0]),
        ),
    ]
    stride = 10
    t_eval = sim.time[::stride]
    ref = simulate_reference(None, masses, t_eval, breakpoints=tuple(trajectory.time))
    compare(pos[::stride], ref, "lcd_inspection_diagonal")
