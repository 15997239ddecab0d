"""Offline figures: simulated seconds per wall second of the twins' own integrators, beside
the reference loop's speed on this machine (:mod:`vib_twin.bench.reference`), and the same equations
by plain solve_ivp at matched accuracy (:mod:`vib_twin.bench.ivp`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from vib_twin.bench.figures import Check, Figure, figure
from vib_twin.bench.ivp import (
    ACCURACY_FLOOR,
    LADDER,
    _state_scale,
    matched_solve_ivp,
    relative_error,
)
from vib_twin.bench.procs import BenchError
from vib_twin.bench.reference import REFERENCE_LABEL, reference_speed
from vib_twin.bench.sizes import Sizes
from vib_twin.config import as_float
from vib_twin.models.joint_rig import RigIntegrator, RigState
from vib_twin.models.linear import FloatArray
from vib_twin.models.reflexion_joint import COMPILED_RTOL, N_DOF, OUTPUT_STEP
from vib_twin.systems import get_system, load_values
from vib_twin.systems.base import segment_steps
from vib_twin.systems.cab_seat import CabSeatTwin
from vib_twin.systems.isolation_table import IsolationTableTwin
from vib_twin.systems.reflexion_joint import (
    CONTROLLER_NODE,
    ReflexionJointTwin,
    YawTestLoop,
    controller_from,
)

CAB_SCENARIO = "bumps_both_sides_4p4kmh"
TABLE_SCENARIO = "lcd_inspection_diagonal"
FIRST_BUMP_S = 2.4  # the cab's base starts moving at 2.457 s in this scenario
TABLE_REPEATS = 20  # a run takes ~30 ms: best of 20 filters other processes' bursts


def best_wall(repeats: int, work: Callable[[], Any]) -> float:
    best = float("inf")
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - start)
    return best


def _overrides(duration: float) -> dict[str, Any]:
    return {"duration": duration} if duration > 0 else {}


def cab_seat_figures(sizes: Sizes) -> list[Figure]:
    system = get_system("cab_seat")
    values = load_values(
        system, None, {"scenario": CAB_SCENARIO, **_overrides(sizes.cab_duration_s)}
    )
    twin = CabSeatTwin(values)
    model = twin.model
    result: dict[str, Any] = {}

    def excitation() -> None:
        result["motion"] = twin.base_motion()

    def run() -> None:
        motion = result["motion"]
        result["response"] = model.simulate(motion.time, motion.displacement, motion.velocity)

    repeats = max(sizes.repeats, 50)  # a run takes ~1 ms: best of many steadies the figure
    road_wall = best_wall(repeats, excitation)
    wall = best_wall(repeats, run)
    motion, response = result["motion"], result["response"]
    simulated = float(motion.time[-1] - motion.time[0])
    ours = simulated / wall
    dt = float(motion.time[1] - motion.time[0])
    speed = figure(
        "cab_seat_offline_speed",
        ours,
        "sim s / wall s",
        20_000.0,
        Check.VALUE_AT_LEAST,
        baseline=reference_speed(1.0 / dt),
        baseline_label=REFERENCE_LABEL,
        note=f"CabSeatModel.simulate() of {CAB_SCENARIO} (z, z', z'' of 4 DOF at 1 kHz from "
        f"the mounts' base motion), {simulated:g} s, best of {repeats}: {wall * 1e3:.2f} ms. "
        f"The excitation (road, tractor body, mount base motion) takes {road_wall * 1e3:.2f} ms "
        f"more: {simulated / (wall + road_wall):,.0f}x end to end",
    )
    minv = np.linalg.inv(model.mass_matrix)
    n = minv.shape[0]
    stiffness, damping = minv @ model.stiffness_matrix, minv @ model.damping_matrix
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-stiffness, -damping]])
    b_q = np.vstack([np.zeros_like(model.base_stiffness), minv @ model.base_stiffness])
    b_v = np.vstack([np.zeros_like(model.base_damping), minv @ model.base_damping])
    k0 = min(int(round(FIRST_BUMP_S / dt)), motion.time.size - 2)
    k1 = min(k0 + int(round(sizes.cab_window_s / dt)), motion.time.size - 1)
    times = motion.time[k0 : k1 + 1]
    q = motion.displacement[k0 : k1 + 1]
    slope = np.diff(q, axis=0) / dt  # first-order hold, as ours: q' piecewise constant

    def rhs(t: float, x: FloatArray) -> FloatArray:
        i = min(max(int((t - times[0]) / dt), 0), slope.shape[0] - 1)
        q_t = q[i] + (t - times[i]) * slope[i]
        out: FloatArray = a @ x + b_q @ q_t + b_v @ slope[i]
        return out

    x0 = np.concatenate([response.position[k0], response.velocity[k0]])
    matched = matched_solve_ivp(rhs, times, x0, response.position[k0 : k1 + 1], n)
    versus = figure(
        "cab_seat_vs_solve_ivp",
        ours,
        "sim s / wall s",
        10.0,
        Check.RATIO_AT_LEAST,
        baseline=matched.speed,
        baseline_label="solve_ivp of x' = A x + B u(t), FOH base",
        note=matched.describe() + f", from t = {times[0]:g} s (first bump)",
    )
    return [speed, versus]


def isolation_table_figures(sizes: Sizes) -> list[Figure]:
    system = get_system("isolation_table")
    values = load_values(
        system, None, {"scenario": TABLE_SCENARIO, **_overrides(sizes.table_duration_s)}
    )
    twin = IsolationTableTwin(values)
    trajectory = twin.planned_trajectory()
    result: dict[str, Any] = {}

    def run() -> None:
        sim = twin.simulation(trajectory)
        result["sim"], result["run"] = sim, sim.run()

    repeats = max(sizes.repeats, TABLE_REPEATS)
    wall = best_wall(repeats, run)
    sim = result["sim"]
    position, velocity, _ = result["run"]
    simulated = float(sim.time[-1])
    ours = simulated / wall
    speed = figure(
        "isolation_table_offline_speed",
        ours,
        "sim s / wall s",
        500.0,
        Check.VALUE_AT_LEAST,
        baseline=reference_speed(1.0 / twin.dt),
        baseline_label=REFERENCE_LABEL,
        note=f"TableSimulation.run() of {TABLE_SCENARIO}, {simulated:g} s at "
        f"{1 / twin.dt:g} Hz (RK4), best of {repeats}: {wall * 1e3:.1f} ms",
    )
    model = twin.model(trajectory)
    offset = sim.equilibrium

    def rhs(t: float, y: FloatArray) -> FloatArray:
        m, c, k, f = model.matrices(model.mass_motion(trajectory.evaluate, np.array([t])))
        x, v = y[:6], y[6:]
        acc = np.linalg.solve(m[0], f[0] - k[0] @ (x + offset) - c[0] @ v)
        out: FloatArray = np.concatenate([v, acc])
        return out

    k1 = min(int(round(sizes.table_window_s / twin.dt)), sim.time.size - 1)
    times = sim.time[: k1 + 1]
    matched = matched_solve_ivp(rhs, times, np.zeros(12), position[: k1 + 1], 6)
    versus = figure(
        "isolation_table_vs_solve_ivp",
        ours,
        "sim s / wall s",
        10.0,
        Check.RATIO_AT_LEAST,
        baseline=matched.speed,
        baseline_label="solve_ivp of M(t) x'' + C(t) x' + K(t) x = F(t)",
        note=matched.describe() + " from the start of the move",
    )
    del velocity
    return [speed, versus]


def reflexion_figures(sizes: Sizes) -> list[Figure]:
    system = get_system("reflexion_joint")
    values = load_values(system, None, {"scenario": "yaw_test", "duration": sizes.yaw_duration_s})
    prefix = f"{CONTROLLER_NODE}."
    reference_rate = as_float(values, prefix + "reference_rate")
    twin = ReflexionJointTwin(values)
    twin.rig()  # loads the compiled kernels (numba's on-disk cache) before any timing
    result: dict[str, Any] = {}

    def yaw() -> None:
        run_twin = ReflexionJointTwin(values)
        loop = YawTestLoop(run_twin, controller_from(values, prefix), reference_rate)
        steps = segment_steps(None, run_twin.control_ns * 1e-9)
        positions = []  # X, x_G, phi at 1 kHz; every message is encoded, then dropped
        while not loop.done:
            columns = loop.run(loop.step + steps)
            columns.segment()
            positions.append(columns.position[:, [0, 3, 4]])
        result["yaw"] = np.concatenate(positions)

    wall = best_wall(sizes.repeats, yaw)
    ours = sizes.yaw_duration_s / wall
    yaw_figure = figure(
        "reflexion_yaw_test_offline_speed",
        ours,
        "sim s / wall s",
        2.0,
        Check.VALUE_AT_LEAST,
        baseline=reference_speed(1e9 / twin.control_ns),
        baseline_label=REFERENCE_LABEL,
        note=f"the offline yaw test's loop over {sizes.yaw_duration_s:g} s (10 kHz control, "
        f"10 RK4 substeps, compiled), messages encoded, best of {sizes.repeats}: {wall:.3f} s",
    )
    # The same closed loop by plain solve_ivp: one RK45 call per control period with the
    # command held (the natural solve_ivp form of a sampled PD), the RHS the compiled
    # closed-form accelerations. Accuracy at 1 kHz against the same loop by our RK4 at 400
    # substeps (h = 0.25 us; 10-200 substeps converge to it, to ~2e-7 relative at 100+):
    # the slider rests on the stop's kink (x_Gd = the stop), where a DOP853 rtol 1e-12
    # reference of the clipped law takes ~4M RHS calls per control period.
    positions = np.array(result["yaw"])
    controller = controller_from(values, prefix)
    period = twin.control_ns * 1e-9
    every = twin.joint_decimation

    def closed_loop(advance: Callable[[RigState, float, float, int], RigState]) -> FloatArray:
        rig = twin.rig()
        out = [rig.state]
        for k in range(twin.steps):
            fx, fz = controller.command(twin.stamp_ns(k) * 1e-9, rig.actuator_state())
            rig.state = advance(rig.state, fx, fz, k)
            if (k + 1) % every == 0:
                out.append(rig.state)
        return np.array(out)

    # like for like: the baseline integrates and runs the PD, builds no message; so is ours
    ours_integrator = twin.rig().integrator
    looped: dict[str, FloatArray] = {}

    def ours_loop() -> None:
        looped["states"] = closed_loop(
            lambda state, fx, fz, k: ours_integrator.advance(state, fx, fz)
        )

    loop_wall = best_wall(sizes.repeats, ours_loop)
    if not np.array_equal(looped["states"][:, :3], positions):
        raise BenchError("the closed loop without messages is not the offline run's")
    fine = RigIntegrator(twin.rig().dynamics, period, 400)
    reference = closed_loop(lambda state, fx, fz, k: fine.advance(state, fx, fz))
    ours_error = relative_error(positions, reference[:, :3])
    threshold = max(ours_error, ACCURACY_FLOOR)
    scale = _state_scale(np.abs(reference).max(axis=0), 3)
    accelerations = twin.rig().dynamics.accelerations

    def baseline(rtol: float) -> tuple[FloatArray, float, int]:
        calls = 0

        def per_period(state: RigState, fx: float, fz: float, k: int) -> RigState:
            nonlocal calls

            def rhs(t: float, y: FloatArray) -> FloatArray:
                x, xg, phi, xd, xgd, phid = (float(v) for v in y)
                acc = accelerations((x, xg, phi, xd, xgd, phid), fx, fz)
                out: FloatArray = np.array([xd, xgd, phid, *acc])
                return out

            span = (k * period, (k + 1) * period)
            sol = solve_ivp(rhs, span, state, method="RK45", rtol=rtol, atol=rtol * 1e-3 * scale)
            calls += int(sol.nfev)
            x, xg, phi, xd, xgd, phid = (float(v) for v in sol.y[:, -1])
            return (x, xg, phi, xd, xgd, phid)

        start = time.perf_counter()
        states = closed_loop(per_period)
        return states, time.perf_counter() - start, calls

    for rtol in LADDER:
        states, baseline_wall, calls = baseline(rtol)
        baseline_error = relative_error(states[:, :3], reference[:, :3])
        if baseline_error <= threshold:
            break
    else:
        raise BenchError(f"no RK45 tolerance down to {LADDER[-1]:g} reached {threshold:.1e}")
    baseline_speed = sizes.yaw_duration_s / baseline_wall
    yaw_versus = figure(
        "reflexion_yaw_test_vs_solve_ivp",
        sizes.yaw_duration_s / loop_wall,
        "sim s / wall s",
        10.0,
        Check.RATIO_AT_LEAST,
        baseline=baseline_speed,
        baseline_label="solve_ivp RK45 per control period of the rig's closed loop",
        note=f"ours: the same loop by the compiled RK4 (10 substeps) and the PD, no messages "
        f"(bit for bit the offline run's states; with every message encoded {ours:.2f} sim s/s, "
        f"{ours / baseline_speed:.1f}x); RK45 rtol={rtol:g} (loosest of the ladder with error "
        f"<= {threshold:.1e}; error {baseline_error:.1e}, ours {ours_error:.1e} vs our RK4 at "
        f"400 substeps) over {sizes.yaw_duration_s:g} s, {twin.steps} solve_ivp calls, "
        f"{calls} RHS calls of the compiled RigDynamics.accelerations",
    )
    free_values = load_values(
        system, None, {"scenario": "free_response", "duration": sizes.free_duration_s}
    )
    free_twin = ReflexionJointTwin(free_values)
    model = free_twin.model
    x0 = free_twin.initial_state()
    steps = int(round(sizes.free_duration_s / OUTPUT_STEP))
    free_times = np.arange(steps + 1, dtype=np.float64) * OUTPUT_STEP
    model.simulate((0.0, free_times[1]), x0)  # the kernels loaded, as for the rig

    def free() -> None:
        result["free"] = model.simulate((0.0, float(free_times[-1])), x0, t_eval=free_times)

    free_wall = best_wall(sizes.repeats, free)
    run = result["free"]
    free_ours = sizes.free_duration_s / free_wall
    free_figure = figure(
        "reflexion_free_response_offline_speed",
        free_ours,
        "sim s / wall s",
        5.0,
        Check.VALUE_AT_LEAST,
        baseline=reference_speed(1.0 / OUTPUT_STEP),
        baseline_label=REFERENCE_LABEL,
        note=f"ReflexionJointModel.simulate (compiled DOP853, rtol {COMPILED_RTOL:g}, contact "
        f"switches located) of free_response over {sizes.free_duration_s:g} s at 10 kHz, "
        f"best of {sizes.repeats}: {free_wall * 1e3:.1f} ms, {run.rhs_evaluations} RHS calls",
    )
    free_matched = matched_solve_ivp(
        model.compiled_rhs(), free_times, x0, run.state[:, :N_DOF], N_DOF
    )
    free_versus = figure(
        "reflexion_free_response_vs_solve_ivp",
        free_ours,
        "sim s / wall s",
        10.0,
        Check.RATIO_AT_LEAST,
        baseline=free_matched.speed,
        baseline_label="solve_ivp of the 7-DOF eq. 1 (clipped end-stop law)",
        note=free_matched.describe() + "; RHS: the compiled kernel ours steps",
    )
    return [yaw_figure, yaw_versus, free_figure, free_versus]
