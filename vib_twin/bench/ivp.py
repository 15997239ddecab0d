"""Plain ``scipy.integrate.solve_ivp`` at the accuracy of ours, for the offline baselines.

Accuracy is matched against a tight reference (DOP853, rtol 1e-12) of the same equations
from the same initial state over the same window. The error of a run is the largest over
the coordinates of max|z - z_ref| / max|z_ref| (coordinates mix metres and radians; see
:func:`relative_error`). The
baseline is the loosest RK45 tolerance of a ladder whose error is at most
``max(error of ours, 1e-6)``: as accurate as ours, and never asked to beat 1e-6.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from vib_twin.bench.procs import BenchError
from vib_twin.models.linear import FloatArray

Rhs = Callable[[float, FloatArray], FloatArray]

ACCURACY_FLOOR = 1e-6
REFERENCE_RTOL = 1e-12
LADDER = (1e-3, 1e-4, 1e-5, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9)


@dataclass(frozen=True)
class Matched:
    wall_s: float
    simulated_s: float
    rtol: float
    error: float  # solve_ivp's, vs the reference
    ours_error: float
    threshold: float
    nfev: int

    @property
    def speed(self) -> float:
        return self.simulated_s / self.wall_s

    def describe(self) -> str:
        return (
            f"RK45 rtol={self.rtol:g} (loosest of the ladder with error <= {self.threshold:.1e}; "
            f"error {self.error:.1e}, ours {self.ours_error:.1e} vs DOP853 rtol=1e-12) over "
            f"{self.simulated_s:g} s, {self.nfev} RHS calls"
        )


def relative_error(z: FloatArray, reference: FloatArray) -> float:
    """Largest per-coordinate error over that coordinate's peak; a coordinate that stays
    near zero (the cab's roll on a symmetric road) is scaled by 1e-3 of the largest peak."""
    peaks = np.abs(reference).max(axis=0)
    scale = np.maximum(peaks, max(1e-3 * float(peaks.max()), 1e-300))
    return float((np.abs(z - reference).max(axis=0) / scale).max())


def _solve(
    rhs: Rhs, times: FloatArray, x0: FloatArray, method: str, rtol: float, scale: FloatArray
) -> tuple[FloatArray, int, float]:
    start = time.perf_counter()
    sol = solve_ivp(
        rhs,
        (float(times[0]), float(times[-1])),
        x0,
        method=method,
        rtol=rtol,
        atol=rtol * 1e-3 * scale,
        t_eval=times,
    )
    wall = time.perf_counter() - start
    if not sol.success:
        raise BenchError(f"solve_ivp {method} rtol={rtol:g} failed: {sol.message}")
    y: FloatArray = np.asarray(sol.y.T, dtype=np.float64)
    return y, int(sol.nfev), wall


def _state_scale(peaks: FloatArray, n_coords: int) -> FloatArray:
    """Per-state magnitude for atol: a state that stays near zero gets 1e-3 of the largest
    of its kind (coordinates, rates), so no state asks for an absurd absolute tolerance."""
    scale = peaks.copy()
    for part in (slice(0, n_coords), slice(n_coords, None)):
        floor = max(1e-3 * float(peaks[part].max(initial=0.0)), 1e-12)
        scale[part] = np.maximum(peaks[part], floor)
    return scale


def matched_solve_ivp(
    rhs: Rhs, times: FloatArray, x0: FloatArray, ours: FloatArray, n_coords: int
) -> Matched:
    """Time the loosest RK45 run as accurate as ``ours`` (the coordinates at ``times``)."""
    rough, _, _ = _solve(rhs, times, x0, "RK45", 1e-6, np.ones_like(x0))
    scale = _state_scale(np.abs(rough).max(axis=0), n_coords)
    reference, _, _ = _solve(rhs, times, x0, "DOP853", REFERENCE_RTOL, scale)
    ours_error = relative_error(ours[:, :n_coords], reference[:, :n_coords])
    threshold = max(ours_error, ACCURACY_FLOOR)
    for rtol in LADDER:
        y, nfev, wall = _solve(rhs, times, x0, "RK45", rtol, scale)
        error = relative_error(y[:, :n_coords], reference[:, :n_coords])
        if error <= threshold:
            return Matched(
                wall, float(times[-1] - times[0]), rtol, error, ours_error, threshold, nfev
            )
    raise BenchError(
        f"no RK45 tolerance down to {LADDER[-1]:g} reached the error {threshold:.1e} of ours"
    )
