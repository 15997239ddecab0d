"""Tests of vib_twin.excitation.stage: XY-stage moves, raster scans, sine motion.

The reference motion is written here independently of the module: closed-form
trapezoidal / S-curve formulas built from the move's symmetry, not from breakpoints.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import EPS
from numpy.typing import NDArray
from scipy.integrate import cumulative_trapezoid  # type: ignore[import-untyped, unused-ignore]

from vib_twin.excitation.errors import ExcitationError
from vib_twin.excitation.stage import (
    STAGE_JOINTS,
    TIME_RESOLUTION,
    AxisMove,
    Breakpoint,
    StageTrajectory,
    plan_moves,
    raster_scan,
    sine_hermite_error_bound,
    sine_trajectory,
)

Array = NDArray[np.float64]

# Seed paper, Table 2: the stage moves (SI).
X_MOVE = AxisMove(stroke=1.4, speed=0.2, acceleration=0.5)
Y_MOVE = AxisMove(stroke=0.6, speed=0.083, acceleration=0.5)
S_MOVE = AxisMove(stroke=0.5, speed=0.2, acceleration=0.5, jerk=5.0)  # tj = 0.1 s, ta = 0.3 s


# ------------------------------------------------------------ reference motion


def exact_move(
    t: float, stroke: float, speed: float, accel: float, jerk: float | None = None
) -> tuple[float, float, float]:
    """(p, v, a) at t of a rest-to-rest move started at t = 0 from p = 0.

    Speeding-up half of length T1: trapezoid a = A; S-curve a = J u, A, then the mirror
    image (a(u) = a(T1 - u), v(u) = V - v(T1 - u)). Cruise at V. The slowing-down half is
    the speeding-up half run backwards: p(t) = L - p_up(T - t).
    """
    length, d = abs(stroke), math.copysign(1.0, stroke)
    tj = 0.0 if jerk is None else accel / jerk
    t1 = speed / accel + tj
    d1 = speed * t1 / 2.0
    tc = (length - 2.0 * d1) / speed
    total = 2.0 * t1 + tc

    def up(u: float) -> tuple[float, float, float]:
        if jerk is None:
            return accel * u * u / 2.0, accel * u, accel
        if u < tj:
            return jerk * u**3 / 6.0, jerk * u * u / 2.0, jerk * u
        if u < t1 - tj:
            w = u - tj
            return (
                jerk * tj**3 / 6.0 + jerk * tj**2 / 2.0 * w + accel * w * w / 2.0,
                jerk * tj**2 / 2.0 + accel * w,
                accel,
            )
        r = t1 - u
        return speed * u - d1 + jerk * r**3 / 6.0, speed - jerk * r * r / 2.0, jerk * r

    if t < 0.0:
        p, v, a = 0.0, 0.0, 0.0
    elif t < t1:
        p, v, a = up(t)
    elif t < t1 + tc:
        p, v, a = d1 + speed * (t - t1), speed, 0.0
    elif t < total:
        pu, vu, au = up(total - t)
        p, v, a = length - pu, vu, -au
    else:
        p, v, a = length, 0.0, 0.0
    return d * p, d * v, d * a


def exact_moves(t: Array, moves: list[AxisMove], p0: float) -> tuple[Array, Array, Array]:
    """Reference state of one joint running ``moves`` back to back from t = 0."""
    p, v, a = np.full(t.shape, p0), np.zeros(t.shape), np.zeros(t.shape)
    start, pos = 0.0, p0
    for m in moves:
        t_move = start + m.dwell_before
        for i, ti in enumerate(t):
            if ti >= start:
                dp, dv, da = exact_move(ti - t_move, m.stroke, m.speed, m.acceleration, m.jerk)
                p[i], v[i], a[i] = pos + dp, dv, da
        start, pos = start + m.duration, pos + m.stroke
    return p, v, a


def fine_grid(tr: StageTrajectory, dt: float, margin: float = 0.5) -> Array:
    """Uniform grid plus every point time and the float just before it (left limits)."""
    uniform = np.arange(tr.start_time - margin, tr.end_time + margin, dt)
    left = np.nextafter(tr.time, -np.inf)
    grid: Array = np.unique(np.concatenate([uniform, tr.time, left]))
    return grid


def table2() -> StageTrajectory:
    return plan_moves(STAGE_JOINTS, [[X_MOVE], [Y_MOVE]], (0.25, -0.1))


# ---------------------------------------------------------------- Table 2 moves


def test_table2_peaks_durations_and_end_positions() -> None:
    tr = table2()
    np.testing.assert_allclose(tr.peak_speed(), [0.2, 0.083], rtol=1e-12)
    np.testing.assert_allclose(tr.peak_acceleration(), [0.5, 0.5], rtol=1e-9)
    t_y = 0.6 / 0.083 + 0.083 / 0.5
    assert X_MOVE.duration == pytest.approx(7.4, rel=1e-14)
    assert Y_MOVE.duration == pytest.approx(t_y, rel=1e-14)
    assert tr.start_time == 0.0
    assert tr.end_time == pytest.approx(7.4, rel=1e-14)
    assert tr.duration == pytest.approx(7.4, rel=1e-14)
    # Independent of the analytic peaks: the maxima on a fine grid.
    grid = fine_grid(tr, 1e-4)
    _, v, a = tr.evaluate(grid)
    np.testing.assert_allclose(np.abs(v).max(axis=0), [0.2, 0.083], rtol=1e-12)
    np.testing.assert_allclose(np.abs(a).max(axis=0), [0.5, 0.5], rtol=1e-9)
    # Ends at start + stroke and stays there; y finishes first and holds until x ends.
    p_end, v_end, a_end = tr.evaluate([tr.end_time, tr.end_time + 3.0])
    np.testing.assert_allclose(p_end, [[1.65, 0.5], [1.65, 0.5]], atol=1e-15)
    np.testing.assert_array_equal(v_end, 0.0)
    np.testing.assert_array_equal(a_end, 0.0)
    t_hold = np.linspace(t_y, 7.4, 50)
    p, v, a = tr.evaluate(t_hold)
    np.testing.assert_allclose(p[:, 1], 0.5, atol=1e-12)
    np.testing.assert_allclose(v[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(a[:, 1], 0.0, atol=1e-9)
    assert np.all(v[:-1, 0] > 0.0)  # x still moving meanwhile


def test_breakpoints_cover_phases_with_right_limit_accelerations() -> None:
    points = X_MOVE.breakpoints(t0=2.0, p0=0.25)
    # each time a sum of the ones before: EPS / 2 of it per addition (and per decimal here)
    times = len(points) * EPS
    np.testing.assert_allclose([b.time for b in points], [2.0, 2.4, 9.0, 9.4], rtol=times)
    np.testing.assert_allclose([b.position for b in points], [0.25, 0.29, 1.61, 1.65])
    np.testing.assert_allclose([b.velocity for b in points], [0.0, 0.2, 0.2, 0.0], atol=1e-15)
    # Right limits: the value of the phase that starts at the breakpoint; at rest after.
    assert [b.acceleration for b in points] == [0.5, 0.0, -0.5, 0.0]
    s_points = AxisMove(-0.5, 0.2, 0.5, jerk=5.0, dwell_after=0.3).breakpoints()
    assert len(s_points) == 9  # 7 phases, end of motion, end of dwell
    np.testing.assert_allclose(
        [b.time for b in s_points], [0, 0.1, 0.4, 0.5, 2.5, 2.6, 2.9, 3.0, 3.3], atol=1e-14
    )
    assert [b.jerk for b in s_points] == [-5.0, 0.0, 5.0, 0.0, 5.0, 0.0, -5.0, 0.0, 0.0]
    np.testing.assert_allclose(
        [b.acceleration for b in s_points], [0, -0.5, -0.5, 0, 0, 0.5, 0.5, 0, 0], atol=1e-15
    )
    assert s_points[-1] == Breakpoint(3.3000000000000003, -0.5, 0.0, 0.0, 0.0)


def test_critical_stroke_is_a_triangle_and_critical_speed_has_no_constant_accel() -> None:
    # |stroke| = speed^2/acceleration exactly: allowed, triangular, peak = speed.
    tri = AxisMove(0.08, 0.2, 0.5)
    assert tri.peak_speed == pytest.approx(0.2, rel=1e-12)
    assert tri.duration == pytest.approx(0.8, rel=1e-12)
    assert len(tri.breakpoints()) == 3
    # S-curve at |stroke| = v (v/a + a/j): no cruise; at v = a^2/j: no constant accel.
    assert len(AxisMove(0.1, 0.2, 0.5, jerk=5.0).breakpoints()) == 7
    no_const = AxisMove(1.0, 0.05, 0.5, jerk=5.0)
    assert len(no_const.breakpoints()) == 6
    assert no_const.peak_acceleration == pytest.approx(0.5, rel=1e-9)


# Normal, critical and near-critical moves (a phase of 0..1 ns is dropped).
EDGE_MOVES = [
    X_MOVE,
    S_MOVE,
    AxisMove(0.08, 0.2, 0.5),  # |stroke| = v^2/a: triangle
    AxisMove(0.08 + 1e-10, 0.2, 0.5),  # 0.5 ns of cruise
    AxisMove(-(0.08 - 1e-12), 0.2, 0.5),  # short by round-off
    AxisMove(0.1, 0.2, 0.5, jerk=5.0),  # |stroke| = v (v/a + a/j): no cruise
    AxisMove(0.1 + 1e-10, 0.2, 0.5, jerk=5.0),
    AxisMove(0.1 - 1e-12, 0.2, 0.5, jerk=5.0),
    AxisMove(1.0, 0.05, 0.5, jerk=5.0),  # v = a^2/j: no constant acceleration
    AxisMove(1.0, 0.05 + 1e-10, 0.5, jerk=5.0),
    AxisMove(-1.0, 0.05 - 1e-12, 0.5, jerk=5.0),
    AxisMove(0.01, 0.05, 0.5, jerk=5.0),  # both: the shortest S-curve
    AxisMove(0.01 + 1e-11, 0.05 + 1e-11, 0.5, jerk=5.0),
]


def _step_rounding(b0: Breakpoint, h: float) -> Array:
    """Round-off of one Horner step of the state ``b0`` over ``h`` (position, velocity,
    acceleration): a few (4) roundings of EPS / 2 of its largest term (|p|, |v| h, |a| h^2,
    |j| h^3, and for v and a their derivatives)."""
    v, a, j = abs(b0.velocity), abs(b0.acceleration), abs(b0.jerk)
    terms = [abs(b0.position) + v * h + a * h**2 + j * h**3, v + a * h + j * h**2, a + j * h]
    return 2 * EPS * np.array(terms)


@pytest.mark.parametrize("move", EDGE_MOVES, ids=repr)
def test_breakpoints_chain_exactly_and_respect_the_limits(move: AxisMove) -> None:
    points = move.breakpoints(t0=1.0, p0=-0.2)
    # The times are sums of the phases' durations: each addition, the difference h below
    # and the move's own sum of its durations round by at most EPS / 2 of the end time.
    # Each state is the previous one's Horner step over the phase's own h: its round-off
    # accumulates along the chain (the last position is stored exact, the integrated one
    # differs by the sum); the h here is off by the time bound, times the rate of change.
    time = (len(points) + 1) * EPS * max(abs(b.time) for b in points)
    carried = np.zeros(3)
    for b0, b1 in zip(points, points[1:], strict=False):
        h = b1.time - b0.time
        assert h > TIME_RESOLUTION
        carried += _step_rounding(b0, h)
        v_, a_, j_ = abs(b0.velocity), abs(b0.acceleration), abs(b0.jerk)
        rates = np.array([v_ + a_ * h + j_ * h**2, a_ + j_ * h, j_])
        position, velocity, acceleration = carried + rates * time
        p = b0.position + b0.velocity * h + b0.acceleration * h**2 / 2 + b0.jerk * h**3 / 6
        v = b0.velocity + b0.acceleration * h + b0.jerk * h**2 / 2
        assert p == pytest.approx(b1.position, abs=position)
        assert v == pytest.approx(b1.velocity, abs=velocity)
        if move.jerk is not None:  # S-curve: acceleration continuous too
            assert b0.acceleration + b0.jerk * h == pytest.approx(b1.acceleration, abs=acceleration)
        assert abs(b0.jerk) in (0.0, move.jerk)
    assert points[-1].position == -0.2 + move.stroke
    assert points[-1].time - 1.0 == pytest.approx(move.duration, abs=time)
    assert move.peak_speed == pytest.approx(move.speed, rel=1e-8)
    assert move.peak_acceleration == pytest.approx(move.acceleration, rel=1e-8)
    assert max(abs(b.velocity) for b in points) == pytest.approx(move.peak_speed, rel=1e-12)
    assert max(abs(b.acceleration) for b in points) == pytest.approx(
        move.peak_acceleration, rel=1e-12
    )


# ------------------------------------------------------------- kinematic checks


@pytest.mark.parametrize("which", ["trapezoid", "s_curve"])
def test_position_integrates_velocity_and_velocity_integrates_acceleration(which: str) -> None:
    if which == "trapezoid":
        tr = table2()
    else:
        moves = [[S_MOVE, AxisMove(-0.3, 0.15, 0.4, jerk=2.0, dwell_before=0.2)], [Y_MOVE]]
        tr = plan_moves(STAGE_JOINTS, moves, (0.0, 0.1))
    grid = fine_grid(tr, 1e-5)
    p, v, a = tr.evaluate(grid)
    p_int = p[0] + cumulative_trapezoid(v, grid, axis=0, initial=0.0)
    v_int = v[0] + cumulative_trapezoid(a, grid, axis=0, initial=0.0)
    np.testing.assert_allclose(p_int, p, atol=1e-9)
    np.testing.assert_allclose(v_int, v, atol=1e-9)


def reference_cases() -> dict[str, tuple[list[list[AxisMove]], tuple[float, float]]]:
    return {
        "table2": ([[X_MOVE], [Y_MOVE]], (0.25, -0.1)),
        "s_curve": ([[S_MOVE], [AxisMove(0.2, 0.1, 0.3, jerk=1.5)]], (-0.4, 0.0)),
        "multi": (
            [
                [S_MOVE, AxisMove(-0.8, 0.25, 0.6, dwell_after=0.4), S_MOVE],
                [AxisMove(-0.05, 0.02, 0.1, jerk=1.0, dwell_before=1.3, dwell_after=0.7)],
            ],
            (0.1, 0.3),
        ),
    }


@pytest.mark.parametrize("case", list(reference_cases()))
def test_hermite_reconstruction_equals_exact_profile(case: str) -> None:
    moves, start = reference_cases()[case]
    tr = plan_moves(STAGE_JOINTS, moves, start)
    t = np.random.default_rng(7).uniform(tr.start_time - 1.0, tr.end_time + 1.0, 20_000)
    p, v, a = tr.evaluate(t)
    for j in range(2):
        p_ref, v_ref, a_ref = exact_moves(t, moves[j], start[j])
        np.testing.assert_allclose(p[:, j], p_ref, atol=1e-12, rtol=0)
        np.testing.assert_allclose(v[:, j], v_ref, atol=1e-12, rtol=0)
        # Hermite accelerations come from positions by two divisions by the segment
        # length h: round-off ~ 6 ulp(p) / h^2, 5e-11 m/s^2 on Table 2's 5 ms segment.
        np.testing.assert_allclose(a[:, j], a_ref, atol=1e-9, rtol=0)
    # The points hold the exact state; accelerations are right limits, so compare with
    # the reference 1 ns later (the reference's own breakpoint times differ by round-off).
    for j in range(2):
        p_ref, v_ref, _ = exact_moves(tr.time, moves[j], start[j])
        _, _, a_right = exact_moves(tr.time + 1e-9, moves[j], start[j])
        np.testing.assert_allclose(tr.position[:, j], p_ref, atol=1e-14)
        np.testing.assert_allclose(tr.velocity[:, j], v_ref, atol=1e-14)
        np.testing.assert_allclose(tr.acceleration[:, j], a_right, atol=1e-8)  # jerk * 1 ns


def test_s_curve_peak_jerk_acceleration_and_speed() -> None:
    tr = plan_moves(("stage_x",), [[S_MOVE]], (0.0,))
    assert tr.peak_jerk()[0] == pytest.approx(5.0, rel=1e-9)
    assert tr.peak_acceleration()[0] == pytest.approx(0.5, rel=1e-12)
    assert tr.peak_speed()[0] == pytest.approx(0.2, rel=1e-12)
    assert tr.end_time == pytest.approx(3.0, rel=1e-14)  # 2 (0.4 + 0.1) + 0.5 / 0.2 - 0.5
    # Jerk from finite differences of the acceleration: |da/dt| never exceeds 5 and
    # reaches it; a is continuous (no jump larger than jerk * dt).
    grid = np.arange(0.0, tr.end_time, 1e-4)
    _, _, a = tr.evaluate(grid)
    inside = grid > 0.0
    da_dt = np.diff(a[inside, 0]) / np.diff(grid[inside])
    assert np.abs(da_dt).max() == pytest.approx(5.0, rel=1e-6)
    assert np.abs(np.diff(a[inside, 0])).max() <= 5.0 * 1e-4 * (1 + 1e-9)
    # A trapezoid has zero jerk inside its segments.
    assert table2().peak_jerk().max() < 1e-6


def test_position_and_velocity_are_continuous_at_every_point() -> None:
    moves, start = reference_cases()["multi"]
    tr = plan_moves(STAGE_JOINTS, moves, start)
    left = np.nextafter(tr.time, -np.inf)
    p_l, v_l, a_l = tr.evaluate(left[1:])
    p_r, v_r, a_r = tr.evaluate(tr.time[1:])
    np.testing.assert_allclose(p_l, p_r, atol=1e-12, rtol=0)
    np.testing.assert_allclose(v_l, v_r, atol=1e-12, rtol=0)
    # Acceleration may jump (trapezoid phases of joint x: second move) but is bounded.
    assert np.abs(a_l - a_r).max() == pytest.approx(0.6, rel=1e-9)
    # On a fine grid position and velocity never jump by more than rate * dt.
    grid = np.arange(-0.5, tr.end_time + 0.5, 1e-4)
    p, v, _ = tr.evaluate(grid)
    assert np.abs(np.diff(p, axis=0)).max() <= 0.25 * 1e-4 * (1 + 1e-9)
    assert np.abs(np.diff(v, axis=0)).max() <= 0.6 * 1e-4 * (1 + 1e-9)


def test_round_off_between_joint_clocks_is_merged() -> None:
    # x reaches its cruise at 0.1 + 0.2 = 0.30000000000000004 s, y starts at 0.3 s: one
    # instant on paper. A 5.6e-17 s segment would make the Hermite acceleration ~1e15.
    x = AxisMove(0.03, 0.1, 0.5, dwell_before=0.1)
    y = AxisMove(0.01, 0.05, 0.5, dwell_before=0.3)
    assert x.breakpoints()[2].time != y.breakpoints()[1].time
    tr = plan_moves(STAGE_JOINTS, [[x], [y]], (0.0, 0.0))
    # sums of the dwells and phases before: EPS / 2 of the time per addition
    times = tr.time.size * EPS
    np.testing.assert_allclose(tr.time, [0.0, 0.1, 0.3, 0.4, 0.5, 0.6], rtol=times)
    np.testing.assert_allclose(tr.peak_acceleration(), [0.5, 0.5], rtol=1e-9)
    t = np.random.default_rng(5).uniform(-0.1, 0.7, 5000)
    p, v, a = tr.evaluate(t)
    for j, move in enumerate((x, y)):
        p_ref, v_ref, a_ref = exact_moves(t, [move], 0.0)
        np.testing.assert_allclose(p[:, j], p_ref, atol=1e-12, rtol=0)
        np.testing.assert_allclose(v[:, j], v_ref, atol=1e-12, rtol=0)
        np.testing.assert_allclose(a[:, j], a_ref, atol=1e-9, rtol=0)


def test_evaluate_returns_points_and_holds_outside() -> None:
    tr = table2()
    p, v, a = tr.evaluate(tr.time)
    np.testing.assert_allclose(p, tr.position, atol=1e-14)
    np.testing.assert_allclose(v, tr.velocity, atol=1e-14)
    np.testing.assert_allclose(a, tr.acceleration, atol=1e-9)
    p, v, a = tr.evaluate([-5.0, -1e-9, 7.4 + 1e-9, 100.0])
    np.testing.assert_allclose(p, [[0.25, -0.1]] * 2 + [[1.65, 0.5]] * 2, atol=1e-15)
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(a, 0.0)
    # A hand-made trajectory that starts moving is held still before its first point.
    hand = StageTrajectory(
        ("stage_x",),
        np.array([1.0, 2.0]),
        np.array([[0.0], [1.0]]),
        np.ones((2, 1)),
        np.zeros((2, 1)),
    )
    p, v, _ = hand.evaluate([0.5, 1.5, 2.5])
    np.testing.assert_allclose(p[:, 0], [0.0, 0.5, 1.0])
    np.testing.assert_allclose(v[:, 0], [0.0, 1.0, 0.0])


def test_evaluate_of_many_times_equals_each_time_alone() -> None:
    """One vectorised call over 1e5 times, row for row (speed is for benchmarks, not timed here)."""
    tr = plan_moves(STAGE_JOINTS, *reference_cases()["multi"])
    t = np.random.default_rng(1).uniform(-1.0, tr.end_time + 1.0, 100_000)
    p, v, a = tr.evaluate(t)
    assert p.shape == v.shape == a.shape == (100_000, 2)
    for i in range(0, 100_000, 997):  # one time at a time gives the same rows
        pi, vi, ai = tr.evaluate(float(t[i]))
        np.testing.assert_array_equal(pi[0], p[i])
        np.testing.assert_array_equal(vi[0], v[i])
        np.testing.assert_array_equal(ai[0], a[i])
    p1, _, _ = tr.evaluate(float(t[3]))
    assert p1.shape == (1, 2)
    np.testing.assert_array_equal(p1[0], p[3])


# ------------------------------------------------------------------ raster scan

LINE = AxisMove(stroke=1.0, speed=0.2, acceleration=0.5, dwell_after=0.5)  # 5.4 s a line
STEP = AxisMove(stroke=0.1, speed=0.3, acceleration=3.0)  # 0.1/0.3 + 0.1 = 0.433 s


def test_raster_scan_holds_still_during_dwell() -> None:
    tr = raster_scan(LINE, STEP, lines=3)
    lines = [(0.0, 5.4), (5.9, 11.3), (11.8, 17.2)]
    dwells = [(5.4, 5.9), (11.3, 11.8)]
    assert tr.end_time == pytest.approx(17.2, rel=1e-14)
    # x: +1, -1, +1; y: 0, 0.1, 0.2 line by line, still while x moves.
    for (t0, t1), x_end, y in zip(lines, [1.0, 0.0, 1.0], [0.0, 0.1, 0.2], strict=True):
        t = np.linspace(t0, t1, 2001)
        p, v, a = tr.evaluate(t)
        np.testing.assert_allclose(p[:, 1], y, atol=1e-12)
        np.testing.assert_allclose(v[:, 1], 0.0, atol=1e-12)
        # At t1 the step starts: a is right-continuous, so check up to just before.
        np.testing.assert_allclose(a[:-1, 1], 0.0, atol=1e-9)
        assert p[-1, 0] == pytest.approx(x_end, abs=1e-12)
        assert np.abs(v[:, 0]).max() == pytest.approx(0.2, rel=1e-12)
    # During each dwell x holds exactly still while y makes its whole step.
    for (t0, t1), x_hold, (y0, y1) in zip(
        dwells, [1.0, 0.0], [(0.0, 0.1), (0.1, 0.2)], strict=True
    ):
        t = np.linspace(t0, t1, 2001)
        p, v, a = tr.evaluate(t)
        np.testing.assert_allclose(p[:, 0], x_hold, atol=1e-12)
        np.testing.assert_allclose(v[:, 0], 0.0, atol=1e-12)
        np.testing.assert_allclose(a[:-1, 0], 0.0, atol=1e-9)  # next line starts at t1
        assert p[0, 1] == pytest.approx(y0, abs=1e-12)
        assert p[-1, 1] == pytest.approx(y1, abs=1e-12)
        assert np.abs(v[:, 1]).max() == pytest.approx(0.3, rel=1e-9)
        moving = t[np.abs(v[:, 1]) > 0.0]
        assert moving[-1] - t0 == pytest.approx(STEP.duration, abs=1e-3)
    # Round-off between the two axes' clocks is merged: no segment below 1 ns.
    assert np.diff(tr.time).min() > TIME_RESOLUTION


def test_raster_scan_is_plan_moves_with_waits() -> None:
    tr = raster_scan(LINE, STEP, lines=3, start_positions=(-0.5, 0.05))
    lines = [LINE, AxisMove(-1.0, 0.2, 0.5, dwell_after=0.5), AxisMove(1.0, 0.2, 0.5)]
    t_step = STEP.duration
    steps = [
        AxisMove(0.1, 0.3, 3.0, dwell_before=5.4),
        AxisMove(0.1, 0.3, 3.0, dwell_before=11.3 - 5.4 - t_step),
    ]
    same = plan_moves(STAGE_JOINTS, [lines, steps], (-0.5, 0.05))
    np.testing.assert_allclose(tr.time, same.time, atol=1e-12)
    np.testing.assert_allclose(tr.position, same.position, atol=1e-12)
    np.testing.assert_allclose(tr.velocity, same.velocity, atol=1e-12)


def test_raster_scan_rejects_a_step_longer_than_the_dwell() -> None:
    slow = AxisMove(stroke=0.1, speed=0.1, acceleration=0.5)  # 1.2 s
    with pytest.raises(ExcitationError, match=r"scan.dwell_after = 0.5 s is too short.*1.2 s"):
        raster_scan(LINE, slow, lines=2)
    with pytest.raises(ExcitationError, match=r"lines = 0 is invalid"):
        raster_scan(LINE, STEP, lines=0)


# ------------------------------------------------------------------------- sine


def test_sine_trajectory_hermite_error_below_1e9_at_1ms() -> None:
    amp, omega, phase = 0.01, 2.0 * np.pi * 10.0, 0.3  # 10 mm at 10 Hz
    tr = sine_trajectory("stage_x", amp, omega, phase, duration=2.0, step=0.001)
    assert tr.time.size == 2001
    assert tr.end_time == 2.0
    np.testing.assert_allclose(np.diff(tr.time), 0.001, rtol=1e-9)
    t = np.random.default_rng(3).uniform(0.0, 2.0, 100_000)
    p, v, _ = tr.evaluate(t)
    err = np.abs(p[:, 0] - amp * np.sin(omega * t + phase))
    bound = sine_hermite_error_bound(amp, omega, 0.001)
    assert err.max() < 1e-9
    # The error is the cubic-Hermite remainder A w^4 h^4 / 384 (4.1e-10 m here).
    assert 0.8 * bound < err.max() <= bound * (1 + 1e-6)
    # Velocity: the derivative's remainder, sqrt(3)/216 A w^4 h^3 = 1.25e-6 m/s.
    v_err = np.abs(v[:, 0] - amp * omega * np.cos(omega * t + phase)).max()
    assert v_err <= math.sqrt(3.0) / 216.0 * amp * omega**4 * 0.001**3 * (1 + 1e-6)
    # Coarser sampling is visibly worse: h^4 scaling.
    coarse = sine_trajectory("stage_x", amp, omega, phase, duration=2.0, step=0.004)
    p4, _, _ = coarse.evaluate(t)
    err4 = np.abs(p4[:, 0] - amp * np.sin(omega * t + phase)).max()
    assert err4 / err.max() == pytest.approx(256.0, rel=0.05)


# ------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"stroke": 0.0}, r"AxisMove.stroke = 0.0 m is invalid.*\|stroke\| > 0"),
        ({"stroke": -0.0}, r"AxisMove.stroke = -0.0 m is invalid.*non-zero"),
        ({"stroke": math.nan}, r"AxisMove.stroke = nan m is invalid"),
        ({"stroke": True}, r"AxisMove.stroke = True is invalid"),
        ({"speed": 0.0}, r"AxisMove.speed = 0.0 m/s is invalid.*> 0 m/s"),
        ({"speed": -0.2}, r"AxisMove.speed = -0.2 m/s is invalid"),
        ({"acceleration": math.inf}, r"AxisMove.acceleration = inf m/s\^2 is invalid"),
        ({"jerk": 0.0}, r"AxisMove.jerk = 0.0 m/s\^3 is invalid.*or None"),
        ({"dwell_after": -0.5}, r"AxisMove.dwell_after = -0.5 s is invalid.*>= 0 s"),
        ({"dwell_after": 1e-12}, r"AxisMove.dwell_after = 1e-12 s is invalid.*1e-09 s"),
        ({"dwell_before": math.nan}, r"AxisMove.dwell_before = nan s is invalid"),
    ],
)
def test_axis_move_rejects_bad_values(kwargs: dict[str, float], pattern: str) -> None:
    args: dict[str, float] = {"stroke": 1.0, "speed": 0.2, "acceleration": 0.5}
    args.update(kwargs)
    with pytest.raises(ExcitationError, match=pattern):
        AxisMove(**args)


def test_negative_stroke_is_a_direction_not_an_error() -> None:
    tr = plan_moves(("stage_y",), [[AxisMove(-0.6, 0.083, 0.5)]], (0.0,))
    assert tr.position[-1, 0] == -0.6
    assert tr.velocity[:, 0].min() == pytest.approx(-0.083, rel=1e-12)


@pytest.mark.parametrize("stroke", [0.03, -0.03])
def test_speed_too_high_for_stroke_names_the_allowed_speed(stroke: float) -> None:
    allowed = math.sqrt(0.03 * 0.5)  # 0.122474 m/s
    pattern = (
        rf"AxisMove.speed = 0.2 m/s is too high for stroke = {stroke} m at acceleration = "
        rf"0.5 m/s\^2.*\|stroke\| >= speed\^2/acceleration = 0.08 m.*"
        rf"sqrt\(\|stroke\|\*acceleration\) = {allowed:.6g} m/s"
    )
    with pytest.raises(ExcitationError, match=pattern):
        AxisMove(stroke, 0.2, 0.5)


def test_s_curve_feasibility_errors_say_what_is_needed() -> None:
    with pytest.raises(
        ExcitationError,
        match=r"AxisMove.speed = 0.02 m/s is too low.*speed >= acceleration\^2/jerk = 0.05 m/s",
    ):
        AxisMove(1.0, 0.02, 0.5, jerk=5.0)
    v_max = 0.25 * (-0.1 + math.sqrt(0.01 + 4 * 0.09 / 0.5))  # v^2/a + v a/j = |stroke|
    with pytest.raises(
        ExcitationError,
        match=(
            r"AxisMove.speed = 0.2 m/s is too high for stroke = 0.09 m.*jerk = 5.0 m/s\^3.*"
            rf"= 0.1 m; the highest speed this stroke allows .* is {v_max:.6g} m/s"
        ),
    ):
        AxisMove(0.09, 0.2, 0.5, jerk=5.0)
    with pytest.raises(ExcitationError, match=r"shortest full S-curve.*= 0.01 m"):
        AxisMove(-0.005, 0.2, 0.5, jerk=5.0)
    with pytest.raises(ExcitationError, match=r"jerk phase acceleration/jerk.*1e-09 s"):
        AxisMove(1.0, 0.2, 0.5, jerk=1e12)


def good_arrays() -> dict[str, object]:
    return {
        "joint_names": ("stage_x", "stage_y"),
        "time": [0.0, 1.0, 2.0],
        "position": [[0.0, 0.0], [0.5, 0.1], [1.0, 0.2]],
        "velocity": [[0.0, 0.0], [1.0, 0.1], [0.0, 0.0]],
        "acceleration": [[0.0, 0.0]] * 3,
    }


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"time": [0.0, 1.0, 1.0]}, r"time\[2\] = 1.0 s is not after time\[1\] = 1.0 s"),
        ({"time": [0.0, 2.0, 1.0]}, r"time\[2\] = 1.0 s .*strictly increasing"),
        ({"time": [0.0, math.nan, 2.0]}, r"StageTrajectory.time\[1\] = nan s is invalid"),
        (
            {"position": [[0.0, 0.0], [0.5, math.nan], [1.0, 0.2]]},
            r"StageTrajectory.position\[1, 1\] = nan m is invalid",
        ),
        (
            {"velocity": [[0.0, 0.0], [1.0, 0.1]]},
            r"StageTrajectory.velocity has shape \(2, 2\); it must be \(K, J\) = \(3, 2\)",
        ),
        (
            {"time": [0.0], "position": [[0, 0]], "velocity": [[0, 0]], "acceleration": [[0, 0]]},
            r"StageTrajectory.time has shape \(1,\).*at least 2 points",
        ),
        ({"joint_names": ("stage_x", "stage_x")}, r"joint name 'stage_x' is duplicated"),
        ({"joint_names": ("stage_x", "")}, r"joint_names\[1\] = '' is invalid.*non-empty"),
        ({"joint_names": "stage_x"}, r"joint_names = 'stage_x' is invalid"),
        ({"acceleration": "fast"}, r"StageTrajectory.acceleration cannot be read"),
    ],
)
def test_stage_trajectory_rejects_bad_points(change: dict[str, object], pattern: str) -> None:
    fields = good_arrays()
    fields.update(change)
    with pytest.raises(ExcitationError, match=pattern):
        StageTrajectory(**fields)  # type: ignore[arg-type]


def test_stage_trajectory_copies_and_freezes_its_arrays() -> None:
    fields = good_arrays()
    pos = np.array(fields["position"])
    fields["position"] = pos
    tr = StageTrajectory(**fields)  # type: ignore[arg-type]
    pos[1, 0] = 99.0
    assert tr.position[1, 0] == 0.5
    with pytest.raises(ValueError):
        tr.position[1, 0] = 3.0


def test_unknown_joint_and_bad_evaluate_times() -> None:
    tr = table2()
    assert tr.joint_index("stage_y") == 1
    with pytest.raises(ExcitationError, match=r"joint 'stage_z' is unknown.*'stage_x', 'stage_y'"):
        tr.joint_index("stage_z")
    with pytest.raises(ExcitationError, match=r"evaluate.t\[1\] = nan s is invalid"):
        tr.evaluate([0.0, math.nan])
    with pytest.raises(ExcitationError, match=r"t has shape \(2, 2\)"):
        tr.evaluate(np.zeros((2, 2)))


def test_plan_moves_rejects_bad_plans() -> None:
    with pytest.raises(ExcitationError, match=r"plan_moves: joint name 'stage_x' is duplicated"):
        plan_moves(("stage_x", "stage_x"), [[X_MOVE], [Y_MOVE]], (0.0, 0.0))
    with pytest.raises(ExcitationError, match=r"moves has 1 entries for the 2 joints"):
        plan_moves(STAGE_JOINTS, [[X_MOVE]], (0.0, 0.0))
    with pytest.raises(ExcitationError, match=r"start_positions = \(0.0,\) is invalid"):
        plan_moves(STAGE_JOINTS, [[X_MOVE], [Y_MOVE]], (0.0,))
    with pytest.raises(ExcitationError, match=r"start_positions\[1\] = nan m is invalid"):
        plan_moves(STAGE_JOINTS, [[X_MOVE], [Y_MOVE]], (0.0, math.nan))
    with pytest.raises(ExcitationError, match=r"moves\[1\]\[0\] \(joint 'stage_y'\) = 0.6"):
        plan_moves(STAGE_JOINTS, [[X_MOVE], [0.6]], (0.0, 0.0))  # type: ignore[list-item]
    with pytest.raises(ExcitationError, match=r"no joint of .* has a move"):
        plan_moves(STAGE_JOINTS, [[], []], (0.0, 0.0))
    # A joint without moves just holds.
    tr = plan_moves(STAGE_JOINTS, [[X_MOVE], []], (0.0, 0.3))
    np.testing.assert_array_equal(tr.position[:, 1], 0.3)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"amplitude": 0.0}, r"sine_trajectory.amplitude = 0.0 m is invalid"),
        ({"omega": -1.0}, r"sine_trajectory.omega = -1.0 rad/s is invalid"),
        ({"phase": math.nan}, r"sine_trajectory.phase = nan rad is invalid"),
        ({"duration": 0.0}, r"sine_trajectory.duration = 0.0 s is invalid"),
        ({"step": 0.0}, r"sine_trajectory.step = 0.0 s is invalid"),
        ({"step": 1e-8}, r"gives 100000001 points; it must give at most 10000000"),
        ({"joint_name": ""}, r"joint_names\[0\] = '' is invalid"),
    ],
)
def test_sine_trajectory_rejects_bad_values(kwargs: dict[str, object], pattern: str) -> None:
    args: dict[str, object] = {
        "joint_name": "stage_x",
        "amplitude": 0.01,
        "omega": 10.0,
        "phase": 0.0,
        "duration": 1.0,
    }
    args.update(kwargs)
    with pytest.raises(ExcitationError, match=pattern):
        sine_trajectory(**args)  # type: ignore[arg-type]
