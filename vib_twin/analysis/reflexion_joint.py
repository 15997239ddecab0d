"""Analysis of pipe-joint runs: yaw tracking, actuator and constraint loads, durability.

The yaw test (seed 002 §5): the tracking error of the yaw against ``/yaw_test/reference``
after the first period (the start-up transient is not the test), the actuator forces
(Fig. 12) and the rig's constraint forces (Fig. 13), which the rig's structure must carry,
and their rainflow cycles and damage-equivalent loads. Free and forced runs: the ball's X
equilibrium and its ringing frequency (Fig. 7).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.fatigue import damage_equivalent_load, rainflow
from vib_twin.analysis.run import median_rate, run_header, seconds, title
from vib_twin.bag.reader import Bag, JointStateSeries
from vib_twin.models.linear import FloatArray

JOINTS = "/rig/joint_states"
REFERENCE = "/yaw_test/reference"
WRENCH = "/rig/actuator_wrench"
CONSTRAINTS = "/rig/constraint_efforts"
JOINT_NAMES = ("ball_x", "ball_y", "ball_z", "slider_x", "yaw", "pitch", "roll")
HELD = ("ball_y", "ball_z", "pitch", "roll")
DEFAULT_BASQUIN_EXPONENT = 4.0  # steel, unwelded ~4-5; welded details ~3


def actuator_forces(bag: Bag) -> tuple[np.ndarray, FloatArray]:
    """(stamps ns, [F_X, F_Z] rows in N) of /rig/actuator_wrench."""
    stamps, rows = [], []
    for _, msg in bag.messages(WRENCH):
        stamps.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
        f = msg.wrench.force
        rows.append((float(f.x), float(f.z)))
    return np.array(stamps, dtype=np.int64), np.array(rows).reshape(-1, 2)


def _joint_states(bag: Bag, topic: str, names: tuple[str, ...] | None = None) -> JointStateSeries:
    series = bag.joint_states(topic)
    if series.stamp_ns.size == 0:
        raise AnalysisError(f"bag {bag.path}: {topic} has no message")
    if names is not None and series.names != names:
        raise AnalysisError(f"bag {bag.path}: {topic} joints {series.names}, expected {names}")
    return series


def _loads(
    signal: FloatArray, m: float, n_eq: float, steady: np.ndarray | None = None
) -> dict[str, float]:
    """Peak, r.m.s., mean and rainflow of a load history; ``steady`` marks the samples after
    the start-up (the reference starts at full yaw rate while the joint is at rest)."""
    cycles = rainflow(signal)
    after = signal if steady is None or not steady.any() else signal[steady]
    return {
        "peak": float(np.max(np.abs(signal))),
        "peak_after_first_period": float(np.max(np.abs(after))),
        "rms": float(np.sqrt(np.mean(signal**2))),
        "mean": float(np.mean(signal)),
        "cycles": cycles.total,
        "max_range": float(cycles.range.max()) if cycles.range.size else 0.0,
        "damage_equivalent_range": damage_equivalent_load(cycles, m, n_eq),
    }


def _dominant_frequency(t: FloatArray, x: FloatArray, f_min: float) -> float:
    """Frequency (Hz) of the largest periodogram peak above f_min (mean removed)."""
    fs = median_rate(t)
    n = x.size
    spectrum = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n))) ** 2
    freq = np.fft.rfftfreq(n, 1.0 / fs)
    k = int(np.argmax(np.where(freq >= f_min, spectrum, 0.0)))
    if 0 < k < freq.size - 1:  # parabolic interpolation of the peak on a log scale
        a, b, c = np.log(spectrum[k - 1 : k + 2] + 1e-300)
        k_frac = k + 0.5 * (a - c) / (a - 2 * b + c)
        return float(k_frac * fs / n)
    return float(freq[k])


def yaw_test_metrics(bag: Bag, basquin_exponent: float) -> dict[str, Any]:
    joints = _joint_states(bag, JOINTS, JOINT_NAMES)
    j_ns, pos = joints.stamp_ns, joints.position
    reference = _joint_states(bag, REFERENCE)
    r_ns, ref, ref_rate = reference.stamp_ns, reference.position, reference.velocity
    if reference.names[:1] != ("yaw",):
        raise AnalysisError(
            f"bag {bag.path}: {REFERENCE} joints {reference.names}, expected yaw first"
        )
    common, ji, ri = np.intersect1d(j_ns, r_ns, return_indices=True)
    if common.size < 8:
        raise AnalysisError(
            f"bag {bag.path}: only {common.size} stamps common to {JOINTS} and {REFERENCE}"
        )
    t = seconds(common, j_ns[0])
    amplitude = float(np.max(np.abs(ref[:, 0])))
    # phi_d = A sin(w t): w = max|phi_d'| / max|phi_d|, one test period = 2 pi / w
    omega = float(np.max(np.abs(ref_rate[:, 0]))) / amplitude if amplitude > 0 else 0.0
    if not omega > 0:
        raise AnalysisError(f"bag {bag.path}: {REFERENCE} yaw does not move")
    period = 2 * math.pi / omega
    after = t >= period
    if after.sum() < 8:
        raise AnalysisError(
            f"bag {bag.path}: the record ({t[-1]:.3f} s) is not longer than one test period "
            f"({period:.3f} s); the tracking error is measured after the first period"
        )
    error = pos[ji, 4] - ref[ri, 0]
    e_after = error[after]
    e_rms = float(np.sqrt(np.mean(e_after**2)))
    duration = float((j_ns[-1] - j_ns[0]) * 1e-9)
    n_eq = max(duration / period, 1.0)  # equivalent cycles: one per test period
    w_ns, force = actuator_forces(bag)
    constraints = _joint_states(bag, CONSTRAINTS)
    c_ns, c_names, effort = constraints.stamp_ns, constraints.names, constraints.effort
    c_after = seconds(c_ns) >= period
    held = {name: float(np.max(np.abs(pos[:, JOINT_NAMES.index(name)]))) for name in HELD}
    m = basquin_exponent
    w_after = seconds(w_ns) >= period
    j_after = seconds(j_ns) >= period
    return {
        "test_period_s": period,
        "yaw_amplitude_rad": amplitude,
        "tracking": {
            "rms_rad": e_rms,
            "max_rad": float(np.max(np.abs(e_after))),
            "rms_percent_of_amplitude": 100 * e_rms / amplitude,
            "max_before_first_period_rad": float(np.max(np.abs(error[~after])))
            if (~after).any()
            else 0.0,
        },
        "held_dof_max_abs": held,
        "actuator_force_n": {
            name: {
                "peak": float(np.max(np.abs(force[:, i]))),
                "peak_after_first_period": float(np.max(np.abs(force[w_after, i]))),
                "rms_after_first_period": float(np.sqrt(np.mean(force[w_after, i] ** 2))),
            }
            for i, name in enumerate(("F_X", "F_Z"))
        },
        "constraint_forces": {
            name: {"unit": "N" if name.startswith("ball") else "N*m"}
            | _loads(effort[:, i], m, n_eq, c_after)
            for i, name in enumerate(c_names)
        },
        "durability": {
            "basquin_exponent": m,
            "equivalent_cycles": n_eq,
            "actuator_F_X_n": _loads(force[:, 0], m, n_eq, w_after),
            "actuator_F_Z_n": _loads(force[:, 1], m, n_eq, w_after),
            "seal_motion_ball_x_m": _loads(pos[:, 0] - pos[:, 0].mean(), m, n_eq, j_after),
            "slider_x_m": _loads(pos[:, 3] - pos[:, 3].mean(), m, n_eq, j_after),
        },
        "record_s": duration,
    }


def free_metrics(bag: Bag) -> dict[str, Any]:
    joints = _joint_states(bag, JOINTS, JOINT_NAMES)
    j_ns, pos = joints.stamp_ns, joints.position
    t = seconds(j_ns)
    fs = median_rate(t)
    tail = t >= 0.5 * t[-1]
    result: dict[str, Any] = {
        "sample_rate_hz": fs,
        "ball_x_final_mean_m": float(np.mean(pos[tail, 0])),
        "peaks": {name: float(np.max(np.abs(pos[:, i]))) for i, name in enumerate(JOINT_NAMES)},
    }
    early = t <= min(0.1, t[-1])
    if fs >= 2000.0 and early.sum() > 64:
        result["ball_x_ringing_hz"] = _dominant_frequency(t[early], pos[early, 0], 100.0)
    return result


def analyze_bag(bag: Bag, basquin_exponent: float = DEFAULT_BASQUIN_EXPONENT) -> dict[str, Any]:
    result = run_header(bag, "scenario_kind")
    if REFERENCE in bag.topics:
        result["yaw_test"] = yaw_test_metrics(bag, basquin_exponent)
    else:
        result["free"] = free_metrics(bag)
    return result


def summary(result: dict[str, Any]) -> str:
    lines = [title(result)]
    y = result.get("yaw_test")
    if y is not None:
        tr = y["tracking"]
        lines.append(
            f"  yaw tracking after the first period ({y['test_period_s']:.3f} s): r.m.s. "
            f"{tr['rms_rad']:.3e} rad ({tr['rms_percent_of_amplitude']:.3f} % of "
            f"{math.degrees(y['yaw_amplitude_rad']):.2f} deg), max {tr['max_rad']:.3e} rad"
        )
        held = ", ".join(f"{k} {v:.3g}" for k, v in y["held_dof_max_abs"].items())
        lines.append(f"  held DOFs, max |value|: {held}")
        for name, f in y["actuator_force_n"].items():
            lines.append(
                f"  actuator {name}: peak {f['peak']:.4g} N (start-up), after the first "
                f"period peak {f['peak_after_first_period']:.4g} N, r.m.s. "
                f"{f['rms_after_first_period']:.4g} N"
            )
        for name, c in y["constraint_forces"].items():
            lines.append(
                f"  constraint {name:7s}: peak {c['peak']:.4g} {c['unit']} (after the first "
                f"period {c['peak_after_first_period']:.4g}), mean "
                f"{c['mean']:.4g}, max range {c['max_range']:.4g}, DEL "
                f"{c['damage_equivalent_range']:.4g}"
            )
        d = y["durability"]
        lines.append(
            f"  durability (Basquin m = {d['basquin_exponent']:g}, "
            f"{d['equivalent_cycles']:.2f} equivalent cycles): DEL F_X "
            f"{d['actuator_F_X_n']['damage_equivalent_range']:.4g} N, F_Z "
            f"{d['actuator_F_Z_n']['damage_equivalent_range']:.4g} N, seal (ball X) "
            f"{d['seal_motion_ball_x_m']['damage_equivalent_range'] * 1e6:.4g} um"
        )
    f = result.get("free")
    if f is not None:
        lines.append(
            f"  ball X in the second half: {f['ball_x_final_mean_m'] * 1e3:.4f} mm (paper: 0.24 mm)"
        )
        if "ball_x_ringing_hz" in f:
            lines.append(f"  ball X ringing: {f['ball_x_ringing_hz']:.1f} Hz (paper: ~975 Hz)")
    return "\n".join(lines)
