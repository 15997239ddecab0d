"""The rig's closed-form dynamics and its integrator (what the live loop runs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from vib_twin.models.errors import ModelError
from vib_twin.models.joint_rig import JointRig, RigDynamics, RigIntegrator, RigSimulation
from vib_twin.models.reflexion_joint import ReflexionJointModel
from vib_twin.models.yaw_test import PdPositionLaw, YawReference, YawTestController
from vib_twin.systems.reflexion_joint import (
    command_from_message,
    measured_from_message,
    wrench_message,
)

PERIOD = 1e-4


@pytest.fixture(scope="module")
def model() -> ReflexionJointModel:
    return ReflexionJointModel()


def test_closed_form_equals_the_general_7dof_route(model: ReflexionJointModel) -> None:
    # Second formulation: the full eq. 1 (mass matrix, V, pressures, B) with the held
    # coordinates embedded, solved for the free accelerations and the constraint forces.
    general, fast = JointRig(model), RigDynamics(model)
    rng = np.random.default_rng(4)
    for i in range(300):
        q = np.array(
            [rng.normal(0, 3e-4), 0.221 + (rng.normal(0, 2e-3) if i % 2 else 1e-6),
             rng.uniform(-0.5, 0.5)]
        )  # fmt: skip
        qd = rng.normal(0, 1, 3) * np.array([0.01, 0.1, 1.0])
        fx, fz = rng.normal(0, 2e4, 2)
        acc, lam = general.step_quantities(q, qd, np.array([fx, 0, fz, 0, 0, 0]))
        state = (*q, *qd)
        acc_fast = fast.accelerations(state, fx, fz)
        lam_fast = fast.constraint_forces(state, acc_fast[1], acc_fast[2], fz)
        np.testing.assert_allclose(acc_fast, acc, rtol=1e-9, atol=1e-9 * np.abs(acc).max())
        np.testing.assert_allclose(lam_fast, lam, rtol=1e-9, atol=1e-9 * np.abs(lam).max())


def _closed_loop(model: ReflexionJointModel, step, steps: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    eq = model.equilibrium()
    controller = YawTestController(YawReference(equilibrium_x=float(eq[0])), PdPositionLaw())
    rig = RigSimulation(model, PERIOD, 1, (float(eq[0]), 0.221, 0.0, 0.0, 0.0, 0.0))
    out = [rig.state]
    for k in range(steps):
        fx, fz = controller.command(k * PERIOD, rig.actuator_state())
        rig.state = step(rig.state, fx, fz)
        out.append(rig.state)
    return np.array(out)


def test_rk4_substeps_converge_to_a_tight_radau_solution(model: ReflexionJointModel) -> None:
    # The PD closed loop over 20 ms (slider resting on the outer stop, ~1 kHz ball ringing):
    # each control period integrated by Radau at rtol 1e-11 is the reference.
    dyn = RigDynamics(model)

    def radau(s, fx, fz):  # type: ignore[no-untyped-def]
        sol = scipy.integrate.solve_ivp(
            lambda t, y: [y[3], y[4], y[5], *dyn.accelerations(tuple(y), fx, fz)],
            (0.0, PERIOD),
            s,
            method="Radau",
            rtol=1e-11,
            atol=[1e-14, 1e-14, 1e-13, 1e-11, 1e-11, 1e-10],
        )
        return tuple(sol.y[:, -1])

    steps = 200
    reference = _closed_loop(model, radau, steps)
    errors = {}
    for n in (4, 10):
        result = _closed_loop(model, RigIntegrator(dyn, PERIOD, n).advance, steps)
        errors[n] = np.abs(result - reference).max(axis=0)
    # default 10 substeps: sub-10-nm and sub-nrad, and far better than 4
    assert errors[10][0] < 1e-8 and errors[10][1] < 1e-8 and errors[10][2] < 1e-9
    assert errors[10][1] < 0.05 * errors[4][1]


def test_contact_entry_and_exit_on_the_rig(model: ReflexionJointModel) -> None:
    # Push the slider out with F_X at phi = 0: it travels 6 mm, hits the outer stop, bounces
    # a few times, comes to rest pressed on it (the stop then carries F_X at a penetration
    # F_X / k_w, with the ball's seal mode dying out); pull it back: it leaves. The stop
    # never pulls.
    p = model.parameters
    stop = p.d + p.stroke_max
    rig = RigSimulation(model, PERIOD, 10, (2.3e-4, 0.215, 0.0, 0.0, 0.0, 0.0))
    dyn = rig.dynamics
    push = 2000.0
    pushes, penetration = [], []
    for _ in range(5000):
        rig.advance(push, 0.0)
        pushes.append(dyn.contact_force(rig.state[1], rig.state[4]))
        penetration.append(rig.state[1] - stop)
    assert min(pushes) >= 0.0 and max(pushes) > 10 * push  # impacts peak far above F_X
    assert min(penetration[:1000]) < -1e-3 < 0 < max(penetration[:2000])  # free, then in
    rest = slice(4000, 5000)
    assert abs(np.mean(pushes[rest]) / push - 1) < 0.002
    assert abs(np.mean(penetration[rest]) * p.contact_stiffness / push - 1) < 0.002
    for _ in range(500):
        rig.advance(-push, 0.0)
    assert rig.state[1] < stop and dyn.contact_force(rig.state[1], rig.state[4]) == 0.0
    assert rig.state[4] < 0  # moving inwards, free of the stop


def test_held_coordinates_are_exactly_zero_and_nan_commands_refused(
    model: ReflexionJointModel,
) -> None:
    rig = RigSimulation(model, PERIOD, 10, (2.3e-4, 0.221, 0.01, 0.0, 0.0, 0.1))
    rig.advance(100.0, -50.0)
    out = rig.outputs(100.0, -50.0)
    assert [out.position[i] for i in (1, 2, 5, 6)] == [0.0] * 4
    assert [out.velocity[i] for i in (1, 2, 5, 6)] == [0.0] * 4
    before = rig.state
    for bad in (math.nan, math.inf):
        with pytest.raises(ModelError, match="non-finite command"):
            rig.advance(bad, 0.0)
    assert rig.state == before and rig.step_index == 1
    with pytest.raises(ValueError, match="non-finite command"):
        command_from_message(wrench_message(0, (math.nan, 0.0, 1.0)))
    with pytest.raises(ValueError, match="two actuators"):
        command_from_message(wrench_message(0, (1.0, 5.0, 1.0)))
    assert command_from_message(wrench_message(0, (1.5, 0.0, -2.5))) == (1.5, -2.5)


def test_measurements_are_checked() -> None:
    from vib_twin.systems.reflexion_joint import actuator_state_message

    good = actuator_state_message(0, (0.358, -0.01, 0.02, -0.3))
    assert measured_from_message(good) == (0.358, -0.01, 0.02, -0.3)
    with pytest.raises(ValueError, match="non-finite"):
        measured_from_message(actuator_state_message(0, (0.358, math.nan, 0.0, 0.0)))
    good.name = ["x", "z"]
    with pytest.raises(ValueError, match="joint names"):
        measured_from_message(good)


def test_divergence_is_detected(model: ReflexionJointModel) -> None:
    rig = RigSimulation(model, PERIOD, 10, (2.3e-4, 0.221, 0.0, 0.0, 0.0, 0.0))
    assert rig.diverged(0.7854, 0.005) == ""
    rig.state = (2.3e-4, 0.221, 0.9, 0.0, 0.0, 0.0)
    assert "max_yaw" in rig.diverged(0.7854, 0.005)
    rig.state = (2.3e-4, 0.221, 0.0, math.nan, 0.0, 0.0)
    assert "non-finite" in rig.diverged(0.7854, 0.005)
