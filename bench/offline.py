"""Offline figures: simulated seconds per wall second of the twins' own integrators, and the
same equations by plain solve_ivp at matched accuracy (:mod:`bench.ivp`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from bench.figures import Check, Figure, figure
from bench.ivp import matched_solve_ivp
from bench.sizes import Sizes
from vib_twin.config import as_float
from vib_twin.models.linear import FloatArray
from vib_twin.systems import get_system, load_values
from vib_twin.systems.cab_seat import CabSeatTwin
from vib_twin.systems.isolation_table import IsolationTableTwin
from vib_twin.systems.reflexion_joint import (
    CONTROLLER_NODE,
    ReflexionJointTwin,
    controller_from,
    yaw_test_run,
)

CAB_SCENARIO = "bumps_both_sides_4p4kmh"
TABLE_SCENARIO = "lcd_inspection_diagonal"
FIRST_BUMP_S = 2.4  # the cab's base starts moving at 2.457 s in this scenario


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

    repeats = max(sizes.repeats, 20)  # a run takes ~1 ms: best of many steadies the figure
    road_wall = best_wall(repeats, excitation)
    wall = best_wall(repeats, run)
    motion, response = result["motion"], result["response"]
    simulated = float(motion.time[-1] - motion.time[0])
    ours = simulated / wall
    speed = figure(
        "cab_seat_offline_speed",
        ours,
        "sim s / wall s",
        20_000.0,
        Check.VALUE_AT_LEAST,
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
    dt = float(motion.time[1] - motion.time[0])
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

    wall = best_wall(sizes.repeats, run)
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
        note=f"TableSimulation.run() of {TABLE_SCENARIO}, {simulated:g} s at "
        f"{1 / twin.dt:g} Hz (RK4), best of {sizes.repeats}: {wall * 1e3:.1f} ms",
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

    def yaw() -> None:
        twin = ReflexionJointTwin(values)
        for _ in yaw_test_run(twin, controller_from(values, prefix), reference_rate):
            pass

    wall = best_wall(sizes.repeats, yaw)
    yaw_figure = figure(
        "reflexion_yaw_test_offline_speed",
        sizes.yaw_duration_s / wall,
        "sim s / wall s",
        2.0,
        Check.VALUE_AT_LEAST,
        note=f"yaw_test_run over {sizes.yaw_duration_s:g} s (10 kHz control, 10 RK4 "
        f"substeps), messages built, best of {sizes.repeats}: {wall:.3f} s",
    )
    free_values = load_values(
        system, None, {"scenario": "free_response", "duration": sizes.free_duration_s}
    )
    twin = ReflexionJointTwin(free_values)
    x0 = twin.initial_state()

    def free() -> None:
        twin.model.simulate((0.0, sizes.free_duration_s), x0)

    free_wall = best_wall(1, free)
    free_figure = figure(
        "reflexion_free_response_offline_speed",
        sizes.free_duration_s / free_wall,
        "sim s / wall s",
        5.0,
        Check.VALUE_AT_LEAST,
        note=f"ReflexionJointModel.simulate (Radau, rtol 1e-6) of free_response over "
        f"{sizes.free_duration_s:g} s: {free_wall:.2f} s",
    )
    return [yaw_figure, free_figure]
