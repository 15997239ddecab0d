"""Analysis of isolation-table runs: peak response, settling time, residual, VC class."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.run import median_rate, run_header, seconds, title
from vib_twin.analysis.settling import (
    VC_CRITERIA,
    WORSE_THAN_VC_A,
    SettlingResult,
    settling_time,
    third_octave_velocity,
    vc_class,
)
from vib_twin.bag.reader import Bag
from vib_twin.models.isolation_table import DOF_NAMES
from vib_twin.models.linear import FloatArray

TRANSLATION_TOLERANCE = 1e-6  # m: the settling band, 1 um
ROTATION_TOLERANCE = 1e-6  # rad: 1 urad
TABLE_JOINTS = "/table/joint_states"
TRAJECTORY = "/xy_stage/trajectory"
STAGE_JOINTS = "/xy_stage/joint_states"
BAND_WIDTH_CYCLES = 4.35  # a 1/3-octave band (0.23 fc wide) needs T >= 4.35 / fc


def _settling(time: FloatArray, position: FloatArray, move_end: float) -> dict[str, SettlingResult]:
    """Each DOF's settling into its band (translations 1 um, rotations 1 urad)."""
    return {
        name: settling_time(
            time, position[:, i], move_end, TRANSLATION_TOLERANCE if i < 3 else ROTATION_TOLERANCE
        )
        for i, name in enumerate(DOF_NAMES)
    }


def response_metrics(time: FloatArray, position: FloatArray, move_end: float) -> dict[str, float]:
    """Per DOF peak during the move and settling time; ``objective`` = the longest
    settling time (the table is ready when every DOF is)."""
    metrics: dict[str, float] = {}
    settling = _settling(time, position, move_end)
    for name, r in settling.items():
        metrics[f"{name}_peak_during_move"] = r.peak_during_move
        metrics[f"{name}_settling_time"] = r.settling_time
    metrics["objective"] = max(r.settling_time for r in settling.values())
    return metrics


def _vc(velocity: FloatArray, fs: float) -> str:
    """VC class of the translational velocities, the worst axis deciding."""
    duration = velocity.shape[0] / fs
    f_low = max(1.0, BAND_WIDTH_CYCLES / duration)
    if f_low > 80.0:
        return "record too short"
    classes = [vc_class(third_octave_velocity(velocity[:, i], fs, f_low=f_low)) for i in range(3)]
    return min(classes, key=[WORSE_THAN_VC_A, *VC_CRITERIA].index)  # loosest first


def move_end_time(bag: Bag) -> float:
    """When the stage stops: the last point of the planned trajectory in the bag."""
    for _, msg in bag.messages(TRAJECTORY):
        if not msg.points:
            raise AnalysisError(
                f"{bag.where(TRAJECTORY, 0)}: a trajectory without points; "
                "the planned move needs at least its end point"
            )
        last = msg.points[-1].time_from_start
        return float(last.sec) + 1e-9 * float(last.nanosec)
    raise AnalysisError(f"bag {bag.path}: {TRAJECTORY} has no message")


def analyze_bag(bag: Bag) -> dict[str, Any]:
    table = bag.joint_states(TABLE_JOINTS)
    if table.names != DOF_NAMES:
        raise AnalysisError(
            f"bag {bag.path}: {TABLE_JOINTS} joints {table.names}, expected {DOF_NAMES}"
        )
    time = seconds(table.stamp_ns)
    fs = median_rate(time)
    move_end = move_end_time(bag)
    if not time[0] <= move_end < time[-1]:
        raise AnalysisError(
            f"bag {bag.path}: the move ends at {move_end:g} s, outside the record "
            f"(0..{time[-1]:g} s)"
        )
    settling = _settling(time, table.position, move_end)
    dofs: dict[str, Any] = {
        name: {
            "unit": "m" if i < 3 else "rad",
            "tolerance": r.tolerance,
            "peak_during_move": r.peak_during_move,
            "settling_time_s": r.settling_time if r.settled else None,
            "settled": r.settled,
            "residual_amplitude": r.residual_amplitude,
            "final_value": r.final_value,
        }
        for i, (name, r) in enumerate(settling.items())
    }
    worst = max(r.settling_time for r in settling.values())
    peak_h = max(dofs["table_x"]["peak_during_move"], dofs["table_y"]["peak_during_move"])
    peak_v = dofs["table_z"]["peak_during_move"]
    settled_at = move_end + worst
    after = time > settled_at
    result = run_header(bag) | {
        "sample_rate_hz": fs,
        "move_end_s": move_end,
        "dofs": dofs,
        "settling_time_s": worst if math.isfinite(worst) else None,
        "horizontal_exceeds_vertical": bool(peak_h > peak_v),
        "peak_horizontal_m": peak_h,
        "peak_vertical_m": peak_v,
        "vc_class_during_move": _vc(table.velocity[time <= move_end, :3], fs),
        "vc_class_after_settling": (
            _vc(table.velocity[after, :3], fs)
            if math.isfinite(worst) and after.sum() > 8
            else "not settled"
        ),
    }
    if bag.topics.get(STAGE_JOINTS):
        stage = bag.joint_states(STAGE_JOINTS)
        acc = np.gradient(stage.velocity, seconds(stage.stamp_ns), axis=0)
        result["stage"] = {
            name: {
                "peak_speed": float(np.abs(stage.velocity[:, j]).max()),
                "peak_acceleration": float(np.abs(acc[:, j]).max()),
            }
            for j, name in enumerate(stage.names)
        }
    return result


def summary(result: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    lines = [f"{title(result)}; the move ends at {result['move_end_s']:.3f} s"]
    for name, d in result["dofs"].items():
        unit = "um" if d["unit"] == "m" else "urad"
        settle = f"settles in {d['settling_time_s']:.3f} s" if d["settled"] else "does not settle"
        lines.append(
            f"  {name:12s} peak during move {d['peak_during_move'] * 1e6:10.3f} {unit:4s} "
            f"{settle} (band {d['tolerance'] * 1e6:g} {unit}), residual "
            f"{d['residual_amplitude'] * 1e6:.4f} {unit}"
        )
    total = result["settling_time_s"]
    lines.append(
        "  table settled "
        + (f"{total:.3f} s after the move" if total is not None else ": no")
        + f"; horizontal peak {result['peak_horizontal_m'] * 1e6:.2f} um vs vertical "
        f"{result['peak_vertical_m'] * 1e6:.2f} um"
        + (" (horizontal > vertical)" if result["horizontal_exceeds_vertical"] else "")
    )
    lines.append(
        f"  VC class during the move: {result['vc_class_during_move']}; after settling: "
        f"{result['vc_class_after_settling']}"
    )
    for joint, s in result.get("stage", {}).items():
        lines.append(
            f"  {joint}: peak speed {s['peak_speed']:.4f} m/s, peak acceleration "
            f"{s['peak_acceleration']:.4f} m/s^2"
        )
    return "\n".join(lines)
