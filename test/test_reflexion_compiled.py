"""The compiled routes of the pipe-joint twin (issue 6): the same physics, machine code.

* the 7-DOF right-hand side kernel equals the numpy methods of eq. 1;
* the compiled DOP853 (``simulate`` default) converges to a tight scipy reference, keeps the
  paper's free-response physics and locates the stop entries and exits;
* the rig's RK4 kernel is the float sequence of a plain-Python RK4 (bit for bit), for one
  period per call or many; the reused live messages equal the offline ones field by field.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import assert_within

from vib_twin.models.errors import ModelError
from vib_twin.models.joint_rig import RigDynamics, RigIntegrator, _rk4_period
from vib_twin.models.reflexion_joint import (
    MM_PER_M,
    HarmonicForce,
    ReflexionJointModel,
    SimulationResult,
    paper_parameters,
)
from vib_twin.systems.reflexion_joint import (
    ActuatorStateMessage,
    WrenchMessage,
    actuator_state_message,
    wrench_message,
)

# the scipy reference: DOP853 at rtol 1e-12 with the model's event-located contact switches
TIGHT_ATOL = np.array([1e-13] * 4 + [1e-12] * 3 + [1e-10] * 4 + [1e-9] * 3)
PERIOD = 1e-4


@pytest.fixture(scope="module")
def model() -> ReflexionJointModel:
    return ReflexionJointModel(paper_parameters())


def relative_error(state: np.ndarray, reference: np.ndarray) -> float:
    """Largest coordinate error over that coordinate's peak (floored at 1e-3 of the largest)."""
    peaks = np.abs(reference[:, :7]).max(axis=0)
    scale = np.maximum(peaks, 1e-3 * peaks.max())
    return float((np.abs(state[:, :7] - reference[:, :7]).max(axis=0) / scale).max())


def test_compiled_rhs_equals_the_numpy_route(model: ReflexionJointModel) -> None:
    p = model.parameters
    rng = np.random.default_rng(11)
    for i in range(150):
        q = np.array(
            [*rng.normal(0, 3e-4, 3), rng.uniform(p.d + p.stroke_min, p.d + p.stroke_max),
             *rng.uniform(-0.3, 0.3, 2), rng.uniform(-np.pi, np.pi)]
        )  # fmt: skip
        q[3] += (1e-5 if i % 3 == 0 else 0.0) - (0.08 if i % 5 == 0 else 0.0)  # into a stop
        if i % 7 == 0:
            q[4:6] = 0.0  # zero tilt: the 0/0-free pressure forms
        qd = rng.normal(size=7) * np.array([0.01, 0.01, 0.01, 0.5, 1.0, 1.0, 3.0])
        state = np.concatenate([q, qd])
        force = HarmonicForce(tuple(rng.normal(0, 1e4, 6)), 1.3) if i % 2 else None
        t = float(rng.uniform(0, 1))
        for mode in (None, 0, 1, -1):
            expected = model.rhs(t, state, None if force is None else force(t), mode)
            got = model.compiled_rhs(force, mode)(t, state)
            scale = np.abs(expected[7:]).max()
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * scale)


@pytest.fixture(scope="module")
def free_runs(model: ReflexionJointModel) -> dict[str, SimulationResult]:
    """free_response (x_G(0) = d) over 0.15 s at 10 kHz: the first impact and its bounce."""
    x0 = np.zeros(14)
    x0[3] = model.parameters.d
    times = np.arange(1501) * PERIOD
    span = (0.0, float(times[-1]))
    return {
        "reference": model.simulate(
            span, x0, method="DOP853", rtol=1e-12, atol=TIGHT_ATOL, t_eval=times
        ),
        "default": model.simulate(span, x0, t_eval=times),
        "loose": model.simulate(span, x0, rtol=1e-6, t_eval=times),
    }


def test_compiled_dop853_converges_to_a_tight_scipy_reference(
    model: ReflexionJointModel, free_runs: dict[str, SimulationResult]
) -> None:
    reference, default, loose = (free_runs[k] for k in ("reference", "default", "loose"))
    assert default.method == "compiled" and reference.method == "DOP853"
    err = relative_error(default.state, reference.state)
    err_loose = relative_error(loose.state, reference.state)
    assert err < 2e-8  # measured 1.6e-9 (X 7.5e-13 m, x_G 4.8e-11 m, pitch 3.5e-12 rad)
    assert err < 0.2 * err_loose  # rtol 1e-10 against 1e-6: it converges
    assert err_loose < 1e-6
    # the same impact: into and out of the outer stop at the reference's event times
    # (0.0964196 s, 0.0969661 s)
    log, expected = default.switch_log, reference.switch_log
    assert log is not None and expected is not None
    assert log[:, 1].tolist() == expected[:, 1].tolist() == [1.0, 0.0]
    # as close as the trajectories: x_G within err of its peak (relative_error's scale)
    bound = _event_time_bound(model, reference, err * np.abs(reference.state[:, 3]).max())
    assert_within(log[:, 0], expected[:, 0], bound, "entry and exit times (s)")
    assert 0.0964 < log[0, 0] < log[1, 0] < 0.0970


def _event_time_bound(
    model: ReflexionJointModel, reference: SimulationResult, slider_error: float
) -> np.ndarray:
    """How far a run whose slider position x_G is off by ``slider_error`` (m) can place the
    outer stop's entry and exit of ``reference``: the error of the switching function over
    its rate of change there, doubled for the velocity's part in it.

    Entry: the gap x_G - level rises through zero at x_G' (free flight before it). Exit: the
    push k_w eta + c_w eta' falls through zero at k_w x_G' + c_w x_G'' (taken at the last
    sample inside the stop); its error is k_w times the position's.
    """
    p = model.parameters
    assert reference.switch_log is not None
    (t_in, t_out), t, state = reference.switch_log[:, 0], reference.time, reference.state
    before = state[np.searchsorted(t, t_in) - 1]
    k = np.searchsorted(t, t_out) - 1
    slider_acceleration = model.rhs(t[k], state[k], None, 1)[7 + 3]
    push_rate = p.contact_stiffness * state[k, 7 + 3] + p.contact_damping * slider_acceleration
    entry = slider_error / abs(before[7 + 3])
    exit_ = p.contact_stiffness * slider_error / abs(push_rate)
    return 2.0 * np.array([entry, exit_])


def test_compiled_free_response_keeps_the_papers_physics(
    model: ReflexionJointModel, free_runs: dict[str, SimulationResult]
) -> None:
    # seed 002 section 4: a ~975 Hz ball X vibration dying out around X -> 0.24 mm while
    # gravity pitches the nose down and the slider slides out onto the outer stop
    p = model.parameters
    t, state = free_runs["default"].time, free_runs["default"].state
    x = state[:, 0]
    late = t > 0.13
    assert np.mean(x[late]) == pytest.approx(0.24 / MM_PER_M, rel=0.15)
    assert np.mean(x[late]) == pytest.approx(model.equilibrium()[0], rel=0.05)
    early = t < 0.04
    xe = x[early] - np.mean(x[early])
    spec = np.abs(np.fft.rfft(xe * np.hanning(xe.size), n=8 * xe.size))
    freq = np.fft.rfftfreq(8 * xe.size, d=PERIOD)
    assert freq[np.argmax(spec)] == pytest.approx(975.0, rel=0.15)
    assert np.ptp(x[late]) < 0.15 * np.ptp(x[t < 0.01])  # the seals damp it out
    hi = p.d + p.stroke_max
    assert hi < np.max(state[:, 3]) < hi + 1e-5  # onto the stop, held to micrometres
    assert np.min(state[:, 5]) < -1e-3  # nose down
    # the slow mode is the ~3.8 Hz coupled vertical/pitch one
    pitch = [m for m in model.modes() if m.dominant == "ball_pitch" and m.frequency_hz < 100]
    assert pitch and pitch[0].frequency_hz == pytest.approx(3.8, rel=0.15)


def test_impact_entry_and_exit_are_located(model: ReflexionJointModel) -> None:
    # No pressure, no gravity: the slider flies at 0.1 m/s onto the outer stop 0.1 mm away
    # (entry at 1 ms), is stopped within micrometres, bounces once on the ball's recoil and
    # leaves slowly (overdamped stop), entering and leaving when the event-located Radau run
    # does (rtol 1e-9 and 1e-11 give the same four times to 1e-11 s).
    p = dataclasses.replace(
        model.parameters, back_pressure_1=0.0, back_pressure_2=0.0, internal_pressure=0.0
    )
    m = ReflexionJointModel(dataclasses.replace(p, gravity=0.0))
    x0 = np.zeros(14)
    x0[3] = p.d + p.stroke_max - 1e-4
    x0[7 + 3] = 0.1
    times = np.arange(31) * PERIOD
    res = m.simulate((0.0, 3e-3), x0, t_eval=times)
    assert res.contact_switches == 4 and res.switch_log is not None
    assert res.switch_log[:, 1].tolist() == [1.0, 0.0, 1.0, 0.0]
    assert res.switch_log[0, 0] == pytest.approx(1e-3, abs=1e-12)
    assert res.switch_log[-1, 0] < 2e-3
    penetration = res.state[:, 3] - (p.d + p.stroke_max)
    assert 0 < np.max(penetration) < 2e-6
    assert res.state[-1, 3] < p.d + p.stroke_max and -0.05 < res.state[-1, 7 + 3] < 0
    radau = m.simulate((0.0, 3e-3), x0, method="Radau", rtol=1e-10, t_eval=times)
    assert radau.switch_log is not None
    np.testing.assert_allclose(res.switch_log, radau.switch_log, rtol=0, atol=1e-10)
    assert res.state[-1, 7 + 3] == pytest.approx(radau.state[-1, 7 + 3], rel=1e-5)
    assert res.state[-1, 3] == pytest.approx(radau.state[-1, 3], abs=1e-11)
    # the mirror image on the inner stop (mode -1): the same times; and the clipped law
    # integrated without locating the switches
    x0[3], x0[7 + 3] = p.d + p.stroke_min + 1e-4, -0.1
    inner = m.simulate((0.0, 3e-3), x0, t_eval=times)
    assert inner.switch_log is not None
    assert inner.switch_log[:, 1].tolist() == [-1.0, 0.0, -1.0, 0.0]
    np.testing.assert_allclose(inner.switch_log[:, 0], res.switch_log[:, 0], rtol=1e-9)
    plain = m.simulate((0.0, 3e-3), x0, t_eval=times, split_at_contact=False)
    assert plain.contact_switches == 0
    assert plain.state[-1, 7 + 3] == pytest.approx(inner.state[-1, 7 + 3], rel=1e-3)


def test_compiled_forced_run_matches_the_reference(model: ReflexionJointModel) -> None:
    # F_Z = 1e3 sin(2 pi t) N at E from the equilibrium, the slider resting on the stop
    x0 = np.zeros(14)
    x0[:7] = model.equilibrium()
    force = HarmonicForce((0.0, 0.0, 1e3, 0.0, 0.0, 0.0), 1.0)
    times = np.arange(1001) * PERIOD
    span = (0.0, float(times[-1]))
    ours = model.simulate(span, x0, force, t_eval=times)
    reference = model.simulate(
        span, x0, force, method="DOP853", rtol=1e-12, atol=TIGHT_ATOL, t_eval=times
    )
    assert relative_error(ours.state, reference.state) < 1e-8  # measured 2.3e-10 over 2 s
    assert np.max(np.abs(ours.state[:, 2])) > 1e-7  # it really moves in Z
    np.testing.assert_array_equal(force(0.25), [0.0, 0.0, 1e3, 0.0, 0.0, 0.0])


def test_compiled_method_refuses_what_it_cannot_do(model: ReflexionJointModel) -> None:
    x0 = np.zeros(14)
    x0[3] = model.parameters.d
    with pytest.raises(ModelError, match="HarmonicForce"):
        model.simulate((0.0, 1e-3), x0, lambda t, s: np.zeros(6))
    with pytest.raises(ModelError, match="uniform grid"):
        model.simulate((0.0, 1e-3), x0, t_eval=np.array([0.0, 1e-4, 5e-4, 1e-3]))
    with pytest.raises(ModelError, match="uniform grid"):
        model.simulate((0.0, 1e-3), x0, t_eval=np.array([1e-4, 2e-4]))
    with pytest.raises(ModelError, match="6 finite"):
        HarmonicForce((1.0, 2.0), 1.0)
    with pytest.raises(ModelError, match="frequency"):
        HarmonicForce((0.0,) * 6, math.nan)
    # without t_eval: every 0.1 ms; a callable force still works with a scipy method
    res = model.simulate((0.0, 1e-3), x0)
    np.testing.assert_allclose(res.time, np.arange(11) * PERIOD, rtol=0, atol=1e-18)
    scipy_run = model.simulate((0.0, 1e-3), x0, lambda t, s: np.zeros(6), method="DOP853")
    assert scipy_run.state.shape[1] == 14


def test_rig_kernel_is_the_plain_python_rk4_bit_for_bit(model: ReflexionJointModel) -> None:
    # RK4 written out in Python floats around the same accelerations: no fast-math and no
    # fused multiply-add in the kernel, so the very same bits, step after step.
    dyn = RigDynamics(model)
    acc = dyn.accelerations
    h = PERIOD / 10

    def python_rk4(s: tuple[float, ...], fx: float, fz: float) -> tuple[float, ...]:
        x, xg, ph, xd, xgd, phd = s
        for _ in range(10):
            a1 = acc((x, xg, ph, xd, xgd, phd), fx, fz)
            h2 = 0.5 * h
            b = (x + h2 * xd, xg + h2 * xgd, ph + h2 * phd)
            bd = (xd + h2 * a1[0], xgd + h2 * a1[1], phd + h2 * a1[2])
            a2 = acc((*b, *bd), fx, fz)
            c = (x + h2 * bd[0], xg + h2 * bd[1], ph + h2 * bd[2])
            cd = (xd + h2 * a2[0], xgd + h2 * a2[1], phd + h2 * a2[2])
            a3 = acc((*c, *cd), fx, fz)
            e = (x + h * cd[0], xg + h * cd[1], ph + h * cd[2])
            ed = (xd + h * a3[0], xgd + h * a3[1], phd + h * a3[2])
            a4 = acc((*e, *ed), fx, fz)
            h6 = h / 6.0
            x += h6 * (xd + 2.0 * bd[0] + 2.0 * cd[0] + ed[0])
            xg += h6 * (xgd + 2.0 * bd[1] + 2.0 * cd[1] + ed[1])
            ph += h6 * (phd + 2.0 * bd[2] + 2.0 * cd[2] + ed[2])
            xd += h6 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
            xgd += h6 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
            phd += h6 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2])
        return (x, xg, ph, xd, xgd, phd)

    integrator = RigIntegrator(dyn, PERIOD, 10)
    kernel_state: tuple[float, ...] = (2.3e-4, 0.2209, 0.0, 0.0, 0.01, 0.0)
    python_state = kernel_state
    for k in range(300):  # onto the stop and along a yaw swing
        fx, fz = 3e3 * math.sin(k * 0.01), -4e3 * math.cos(k * 0.013)
        kernel_state = integrator.advance(kernel_state, fx, fz)  # type: ignore[arg-type]
        python_state = python_rk4(python_state, fx, fz)
        assert kernel_state == python_state, k
    # one call of ten substeps or ten calls of one: the same bits
    once = _rk4_period(dyn.constants, kernel_state, 1e3, -2e3, h, 10)
    stepped = kernel_state
    for _ in range(10):
        stepped = _rk4_period(dyn.constants, stepped, 1e3, -2e3, h, 1)
    assert once == stepped


def test_reused_live_messages_equal_the_offline_ones() -> None:
    state, wrench = ActuatorStateMessage(), WrenchMessage()
    for ns, values in ((0, (0.358, -0.01, 0.02, -0.3)), (3_000_100_000, (1.5, 2.5, -3.5, 4.5))):
        assert state.fill(ns, values) == actuator_state_message(ns, values)
        assert wrench.fill(ns, values[0], values[2]) == wrench_message(
            ns, (values[0], 0.0, values[2])
        )
    assert state.fill(5, (1.0, 2.0, 3.0, 4.0)) is state.fill(6, (1.0, 2.0, 3.0, 4.0))
