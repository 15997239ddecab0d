"""The pipe joint's run page: the seed 002 §5 yaw test on the rig (tracking, actuator and
constraint forces, rainflow and damage-equivalent ranges) or the joint's free/forced
response (the numbers are ``analysis.reflexion_joint.analyze_bag``'s)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vib_twin.analysis.fatigue import rainflow, range_histogram
from vib_twin.analysis.reflexion_joint import CONSTRAINTS, JOINTS, REFERENCE, actuator_forces
from vib_twin.analysis.report_model import (
    FigureSpec,
    FloatArray,
    Headline,
    Line,
    Marker,
    MarkerKind,
    ModeRow,
    Panel,
    PanelKind,
    Table,
    TwinReport,
    format_number,
)
from vib_twin.analysis.report_panels import (
    mode_markers,
    psd_figure,
    psd_line,
    psd_panel,
    time_figure,
    time_panel,
)
from vib_twin.analysis.run import median_rate, seconds
from vib_twin.bag.reader import Bag

SEED_002_YAW_AMPLITUDE_DEG = 10.0  # phi_d = (pi/18) sin(pi t)
SEED_002_BALL_X_M = 0.24e-3  # Fig. 7: ball X equilibrium
SEED_002_BALL_X_HZ = 975.0
KN = 1e-3  # kN per N: forces are drawn in kN


def _unit(entry: dict[str, Any]) -> str:
    return str(entry["unit"]).replace("*", "·")


def _yaw_headlines(y: dict[str, Any]) -> list[Headline]:
    tr = y["tracking"]
    forces = y["actuator_force_n"]
    constraints = y["constraint_forces"]
    durability = y["durability"]
    headlines = [
        Headline(
            "yaw_amplitude_rad",
            "yaw reference amplitude",
            float(y["yaw_amplitude_rad"]),
            "rad",
            180.0 / math.pi,
            "°",
            f"seed 002: {SEED_002_YAW_AMPLITUDE_DEG:g}°",
        ),
    ]
    headlines += [
        Headline(f"tracking_{key}", f"yaw tracking error {label}", float(tr[field]), unit)
        for key, field, label, unit in (
            ("rms_rad", "rms_rad", "r.m.s. (after the first period)", "rad"),
            ("rms_percent", "rms_percent_of_amplitude", "r.m.s., % of the amplitude", "%"),
            ("max_rad", "max_rad", "max (after the first period)", "rad"),
        )
    ]
    headlines += [
        Headline(
            f"actuator_{name}_{key}_n", f"actuator {name} {label}", float(forces[name][key]), "N"
        )
        for name in ("F_X", "F_Z")
        for key, label in (
            ("peak", "peak"),
            ("peak_after_first_period", "peak after the first period"),
        )
    ]
    headlines += [
        Headline(
            f"constraint_{name}_peak", f"rig constraint {name} peak", float(c["peak"]), _unit(c)
        )
        for name, c in constraints.items()
    ]
    m = float(durability["basquin_exponent"])
    dels = [
        (key, label, unit, durability[key])
        for key, label, unit in (
            ("actuator_F_Z_n", "actuator F_Z", "N"),
            ("actuator_F_X_n", "actuator F_X", "N"),
            ("seal_motion_ball_x_m", "seal motion (ball X)", "m"),
        )
    ]
    if "ball_z" in constraints:
        dels.append(("constraint_ball_z", "rig constraint ball_z", "N", constraints["ball_z"]))
    headlines += [
        Headline(
            f"del_{key}",
            f"damage-equivalent range, {label} (m = {m:g})",
            float(entry["damage_equivalent_range"]),
            unit,
        )
        for key, label, unit, entry in dels
    ]
    return headlines


def _rainflow_panel(signal: FloatArray, entry: dict[str, Any], title: str) -> Panel:
    """Rainflow ranges of a force (drawn in kN) and its damage-equivalent range."""
    del_kn = float(entry["damage_equivalent_range"]) * KN
    edges, counts = range_histogram(rainflow(signal), bins=20)
    return Panel(
        title,
        "cycle range (kN)",
        "cycles",
        (Line(edges * KN, counts, title),),
        (Marker(del_kn, f"DEL {del_kn:.3g} kN", MarkerKind.MODEL),),
        kind=PanelKind.HIST,
    )


def _load_table(constraints: dict[str, Any], durability: dict[str, Any]) -> Table:
    signals = list(constraints.items()) + [
        (k, v | {"unit": "m" if k.endswith("_m") else "N"})
        for k, v in durability.items()
        if isinstance(v, dict)
    ]
    rows = tuple(
        (
            name,
            _unit(c),
            *(
                format_number(c[key])
                for key in ("peak", "mean", "cycles", "max_range", "damage_equivalent_range")
            ),
        )
        for name, c in signals
    )
    return Table(
        "Loads and durability",
        ("signal", "unit", "peak", "mean", "cycles", "max range", "DEL range"),
        rows,
    )


def _yaw_test(bag: Bag, y: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
    constraints = y["constraint_forces"]
    durability = y["durability"]
    joints = bag.joint_states(JOINTS)
    ref = bag.joint_states(REFERENCE)
    w_ns, force = actuator_forces(bag)
    tw = seconds(w_ns)
    cons = bag.joint_states(CONSTRAINTS)
    t0 = int(joints.stamp_ns[0])
    tj = seconds(joints.stamp_ns, t0)
    yaw_i = joints.names.index("yaw")
    common, ji, ri = np.intersect1d(joints.stamp_ns, ref.stamp_ns, return_indices=True)
    error = joints.position[ji, yaw_i] - ref.position[ri, 0]
    first = (Marker(float(y["test_period_s"]), "end of the first period", MarkerKind.EVENT),)
    amp = (
        Marker(SEED_002_YAW_AMPLITUDE_DEG, "seed 002: +10°", MarkerKind.PAPER, "y"),
        Marker(-SEED_002_YAW_AMPLITUDE_DEG, "seed 002: −10°", MarkerKind.PAPER, "y"),
    )
    effort = cons.effort
    tc = seconds(cons.stamp_ns, t0)
    c_lines = tuple(
        Line(tc, effort[:, i] * KN, n) for i, n in enumerate(cons.names) if n.startswith("ball")
    )
    panels = (
        time_panel(
            "yaw (seed 002 §5 test)",
            "yaw (°)",
            (
                Line(tj, np.degrees(joints.position[:, yaw_i]), "yaw"),
                Line(seconds(ref.stamp_ns, t0), np.degrees(ref.position[:, 0]), "reference φ_d"),
            ),
            amp + first,
        ),
        time_panel(
            "yaw tracking error",
            "error (µrad)",
            (Line(seconds(common, t0), error * 1e6, "yaw − φ_d"),),
            first,
        ),
        time_panel(
            "actuator forces at E (Fig. 12)",
            "force (kN)",
            (Line(tw, force[:, 0] * KN, "F_X"), Line(tw, force[:, 1] * KN, "F_Z")),
            first,
        ),
        time_panel("rig constraint forces (Fig. 13)", "force (kN)", c_lines, first),
    )
    fs_w = median_rate(tw)
    markers = mode_markers(rows)
    ball_x = joints.position[:, joints.names.index("ball_x")]
    hist = [
        _rainflow_panel(force[:, 1], durability["actuator_F_Z_n"], "actuator F_Z"),
        _rainflow_panel(force[:, 0], durability["actuator_F_X_n"], "actuator F_X"),
    ]
    if "ball_z" in cons.names:
        hist.append(
            _rainflow_panel(
                effort[:, cons.names.index("ball_z")],
                constraints["ball_z"],
                "rig constraint ball_z",
            )
        )
    m = float(durability["basquin_exponent"])
    figures = (
        time_figure(
            f"Yaw against the reference ({math.degrees(float(y['yaw_amplitude_rad'])):.3g}° "
            "amplitude; seed 002 targets 10°), actuator and constraint forces.",
            panels,
        ),
        psd_figure(
            "Solid red: seed 002's frequencies (Fig. 7); dotted grey: this model's modes.",
            (
                psd_panel(
                    "actuator force PSD",
                    "PSD (N²/Hz)",
                    (psd_line(force[:, 0], fs_w, "F_X"), psd_line(force[:, 1], fs_w, "F_Z")),
                    markers,
                ),
                psd_panel(
                    "ball X (seal) displacement PSD",
                    "PSD (m²/Hz)",
                    (psd_line(ball_x, median_rate(tj), "ball_x"),),
                    markers,
                ),
            ),
        ),
        FigureSpec(
            "rainflow",
            "Rainflow histograms (ASTM E1049-85)",
            f"Cycle ranges in 20 bins; dotted: the damage-equivalent range over "
            f"{float(durability['equivalent_cycles']):.3g} equivalent cycles (Basquin m = {m:g}).",
            tuple(hist),
        ),
    )
    return TwinReport(tuple(_yaw_headlines(y)), figures, (_load_table(constraints, durability),))


def _free_joint(bag: Bag, f: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
    headlines = [
        Headline(
            "ball_x_final_mean_m",
            "ball X equilibrium (second half of the record)",
            float(f["ball_x_final_mean_m"]),
            "m",
            1e3,
            "mm",
            f"seed 002 Fig. 7: {SEED_002_BALL_X_M * 1e3:g} mm",
        ),
    ]
    if "ball_x_ringing_hz" in f:
        headlines.append(
            Headline(
                "ball_x_ringing_hz",
                "ball X ringing frequency",
                float(f["ball_x_ringing_hz"]),
                "Hz",
                reference=f"seed 002: ~{SEED_002_BALL_X_HZ:g} Hz",
            )
        )
    joints = bag.joint_states(JOINTS)
    t = seconds(joints.stamp_ns)
    idx = {n: i for i, n in enumerate(joints.names)}
    panels = (
        time_panel(
            "ball translation",
            "displacement (mm)",
            tuple(
                Line(t, joints.position[:, idx[n]] * 1e3, n) for n in ("ball_x", "ball_y", "ball_z")
            ),
            (Marker(SEED_002_BALL_X_M * 1e3, "seed 002: X̄ 0.24 mm", MarkerKind.PAPER, "y"),),
        ),
        time_panel(
            "joint rotation",
            "angle (°)",
            tuple(
                Line(t, np.degrees(joints.position[:, idx[n]]), n) for n in ("yaw", "pitch", "roll")
            ),
        ),
        time_panel(
            "slider",
            "slider x_G (m)",
            (Line(t, joints.position[:, idx["slider_x"]], "slider_x"),),
        ),
    )
    figures = (
        time_figure("Joint coordinates (seed 002 housing frame).", panels),
        psd_figure(
            "Solid red: seed 002's frequencies; dotted grey: this model's modes.",
            (
                psd_panel(
                    "ball X displacement PSD",
                    "PSD (m²/Hz)",
                    (psd_line(joints.position[:, idx["ball_x"]], median_rate(t), "ball_x"),),
                    mode_markers(rows),
                ),
            ),
        ),
    )
    return TwinReport(tuple(headlines), figures)


def report(bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
    if "yaw_test" in result:
        return _yaw_test(bag, result["yaw_test"], rows)
    return _free_joint(bag, result["free"], rows)
