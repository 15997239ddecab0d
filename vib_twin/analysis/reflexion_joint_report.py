"""The pipe joint's run page: the seed 002 §5 yaw test on the rig (tracking, actuator and
constraint forces, rainflow and damage-equivalent ranges) or the joint's free/forced
response (the numbers are ``analysis.reflexion_joint.analyze_bag``'s)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from vib_twin.analysis.fatigue import rainflow, range_histogram
from vib_twin.analysis.reflexion_joint import (
    CONSTRAINTS,
    JOINTS,
    REFERENCE,
    WRENCH,
    actuator_forces,
)
from vib_twin.analysis.report_model import (
    ANALYZE_REFUSED,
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
    missing_topic,
    mode_markers,
    psd_figure,
    psd_line,
    psd_panel,
    refused,
    sample_rate,
    time_figure,
    time_panel,
)
from vib_twin.analysis.run import seconds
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


def _rainflow_panel(
    signal: FloatArray | None, entry: dict[str, Any] | None, title: str, why: str
) -> Panel:
    """Rainflow ranges of a force (drawn in kN) and its damage-equivalent range (``entry``,
    analyze's; None: no marker); ``signal`` None: an empty panel saying ``why``."""
    if signal is None or signal.size == 0:
        return Panel(title, "cycle range (kN)", "cycles", (), kind=PanelKind.HIST, note=why)
    edges, counts = range_histogram(rainflow(signal), bins=20)
    markers: tuple[Marker, ...] = ()
    if entry is not None:
        del_kn = float(entry["damage_equivalent_range"]) * KN
        markers = (Marker(del_kn, f"DEL {del_kn:.3g} kN", MarkerKind.MODEL),)
    return Panel(
        title,
        "cycle range (kN)",
        "cycles",
        (Line(edges * KN, counts, title),),
        markers,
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


def _recorded(bag: Bag, topic: str) -> bool:
    return bool(bag.topics.get(topic, ("", 0))[1])


def _yaw_test(bag: Bag, y: dict[str, Any], rows: tuple[ModeRow, ...], why: str) -> TwinReport:
    """The yaw test's page from ``y`` (analyze's ``yaw_test``; empty if it refused the record
    for ``why``) and the topics the bag holds (a missing one: its panels empty, saying so)."""
    constraints = y.get("constraint_forces", {})
    durability = y.get("durability", {})
    joints = bag.joint_states(JOINTS) if _recorded(bag, JOINTS) else None
    ref = bag.joint_states(REFERENCE) if _recorded(bag, REFERENCE) else None
    w_ns, force = actuator_forces(bag) if _recorded(bag, WRENCH) else (None, None)
    cons = bag.joint_states(CONSTRAINTS) if _recorded(bag, CONSTRAINTS) else None
    first_stamps = [s.stamp_ns[0] for s in (joints, ref, cons) if s is not None]
    t0 = int(first_stamps[0]) if first_stamps else None
    first = (
        (Marker(float(y["test_period_s"]), "end of the first period", MarkerKind.EVENT),)
        if "test_period_s" in y
        else ()
    )
    amp = (
        Marker(SEED_002_YAW_AMPLITUDE_DEG, "seed 002: +10°", MarkerKind.PAPER, "y"),
        Marker(-SEED_002_YAW_AMPLITUDE_DEG, "seed 002: −10°", MarkerKind.PAPER, "y"),
    )
    yaw_lines, error_lines = [], []
    if joints is not None:
        yaw_i = joints.names.index("yaw")
        yaw_lines.append(
            Line(seconds(joints.stamp_ns, t0), np.degrees(joints.position[:, yaw_i]), "yaw")
        )
    if ref is not None:
        yaw_lines.append(
            Line(seconds(ref.stamp_ns, t0), np.degrees(ref.position[:, 0]), "reference φ_d")
        )
    if joints is not None and ref is not None:
        common, ji, ri = np.intersect1d(joints.stamp_ns, ref.stamp_ns, return_indices=True)
        error = joints.position[ji, yaw_i] - ref.position[ri, 0]
        error_lines.append(Line(seconds(common, t0), error * 1e6, "yaw − φ_d"))
    c_lines: tuple[Line, ...] = ()
    if cons is not None:
        tc = seconds(cons.stamp_ns, t0)
        c_lines = tuple(
            Line(tc, cons.effort[:, i] * KN, n)
            for i, n in enumerate(cons.names)
            if n.startswith("ball")
        )
    f_lines: tuple[Line, ...] = ()
    psd_force: tuple[Line, ...] = ()
    if w_ns is not None and force is not None:
        tw = seconds(w_ns)
        f_lines = (Line(tw, force[:, 0] * KN, "F_X"), Line(tw, force[:, 1] * KN, "F_Z"))
        fs_w = sample_rate(w_ns)
        psd_force = (psd_line(force[:, 0], fs_w, "F_X"), psd_line(force[:, 1], fs_w, "F_Z"))
    no_joints, no_ref = missing_topic(JOINTS), missing_topic(REFERENCE)
    no_wrench, no_cons = missing_topic(WRENCH), missing_topic(CONSTRAINTS)
    panels = (
        time_panel(
            "yaw (seed 002 §5 test)",
            "yaw (°)",
            tuple(yaw_lines),
            amp + first,
            "" if joints is not None and ref is not None else (no_ref if joints else no_joints),
        ),
        time_panel(
            "yaw tracking error",
            "error (µrad)",
            tuple(error_lines),
            first,
            "" if error_lines else (no_ref if joints else no_joints),
        ),
        time_panel(
            "actuator forces at E (Fig. 12)",
            "force (kN)",
            f_lines,
            first,
            "" if f_lines else no_wrench,
        ),
        time_panel(
            "rig constraint forces (Fig. 13)", "force (kN)", c_lines, first, "" if cons else no_cons
        ),
    )
    markers = mode_markers(rows)
    ball_x: tuple[Line, ...] = ()
    if joints is not None:
        ball = joints.position[:, joints.names.index("ball_x")]
        ball_x = (psd_line(ball, sample_rate(joints.stamp_ns), "ball_x"),)
    no_del = refused({ANALYZE_REFUSED: why} if why else {}, "damage-equivalent range")
    hist = [
        _rainflow_panel(
            None if force is None else force[:, 1],
            durability.get("actuator_F_Z_n"),
            "actuator F_Z",
            no_wrench,
        ),
        _rainflow_panel(
            None if force is None else force[:, 0],
            durability.get("actuator_F_X_n"),
            "actuator F_X",
            no_wrench,
        ),
    ]
    if cons is None or "ball_z" in cons.names:
        hist.append(
            _rainflow_panel(
                None if cons is None else cons.effort[:, cons.names.index("ball_z")],
                constraints.get("ball_z"),
                "rig constraint ball_z",
                no_cons,
            )
        )
    if why:  # analyze gave no damage-equivalent ranges: the histograms say why they lack one
        hist = [p if p.note else replace(p, note=no_del) for p in hist]
    m = float(durability.get("basquin_exponent", math.nan))
    amplitude = (
        f"({math.degrees(float(y['yaw_amplitude_rad'])):.3g}° amplitude; seed 002 targets 10°)"
        if "yaw_amplitude_rad" in y
        else "(seed 002 targets 10°)"
    )
    equivalent = (
        f"over {float(durability['equivalent_cycles']):.3g} equivalent cycles (Basquin m = {m:g})"
        if durability
        else "(none: no analysis of the record)"
    )
    figures = (
        time_figure(
            f"Yaw against the reference {amplitude}, actuator and constraint forces.", panels
        ),
        psd_figure(
            "Solid red: seed 002's frequencies (Fig. 7); dotted grey: this model's modes.",
            (
                psd_panel(
                    "actuator force PSD",
                    "PSD (N²/Hz)",
                    psd_force,
                    markers,
                    "" if psd_force else no_wrench,
                ),
                psd_panel(
                    "ball X (seal) displacement PSD",
                    "PSD (m²/Hz)",
                    ball_x,
                    markers,
                    "" if ball_x else no_joints,
                ),
            ),  # fmt: skip
        ),
        FigureSpec(
            "rainflow",
            "Rainflow histograms (ASTM E1049-85)",
            f"Cycle ranges in 20 bins; dotted: the damage-equivalent range {equivalent}.",
            tuple(hist),
        ),
    )
    if not y:
        return TwinReport((), figures)
    return TwinReport(tuple(_yaw_headlines(y)), figures, (_load_table(constraints, durability),))


def _free_joint(bag: Bag, f: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
    """The joint's free or forced response from ``f`` (analyze's ``free``; empty if it
    refused the record) and ``/rig/joint_states``."""
    headlines = []
    if "ball_x_final_mean_m" in f:
        headlines.append(
            Headline(
                "ball_x_final_mean_m",
                "ball X equilibrium (second half of the record)",
                float(f["ball_x_final_mean_m"]),
                "m",
                1e3,
                "mm",
                f"seed 002 Fig. 7: {SEED_002_BALL_X_M * 1e3:g} mm",
            )
        )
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
    no_joints = "" if _recorded(bag, JOINTS) else missing_topic(JOINTS)
    ball: tuple[Line, ...] = ()
    rotation: tuple[Line, ...] = ()
    slider: tuple[Line, ...] = ()
    psd: tuple[Line, ...] = ()
    if not no_joints:
        joints = bag.joint_states(JOINTS)
        t = seconds(joints.stamp_ns)
        idx = {n: i for i, n in enumerate(joints.names)}
        ball = tuple(
            Line(t, joints.position[:, idx[n]] * 1e3, n) for n in ("ball_x", "ball_y", "ball_z")
        )
        rotation = tuple(
            Line(t, np.degrees(joints.position[:, idx[n]]), n) for n in ("yaw", "pitch", "roll")
        )
        slider = (Line(t, joints.position[:, idx["slider_x"]], "slider_x"),)
        psd = (psd_line(joints.position[:, idx["ball_x"]], sample_rate(joints.stamp_ns), "ball_x"),)
    panels = (
        time_panel(
            "ball translation",
            "displacement (mm)",
            ball,
            (Marker(SEED_002_BALL_X_M * 1e3, "seed 002: X̄ 0.24 mm", MarkerKind.PAPER, "y"),),
            no_joints,
        ),
        time_panel("joint rotation", "angle (°)", rotation, (), no_joints),
        time_panel("slider", "slider x_G (m)", slider, (), no_joints),
    )
    figures = (
        time_figure("Joint coordinates (seed 002 housing frame).", panels),
        psd_figure(
            "Solid red: seed 002's frequencies; dotted grey: this model's modes.",
            (
                psd_panel(
                    "ball X displacement PSD", "PSD (m²/Hz)", psd, mode_markers(rows), no_joints
                ),
            ),
        ),
    )
    return TwinReport(tuple(headlines), figures)


def report(bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
    # a yaw-test bag gets the yaw test's page even if analyze took it for a free run (no
    # reference recorded) or refused it: a comparison with a whole test overlays its figures
    if "yaw_test" in result or (bag.config or {}).get("scenario_kind") == "yaw_test":
        y = result.get("yaw_test", {})
        why = str(result.get(ANALYZE_REFUSED, "" if y else missing_topic(REFERENCE)))
        return _yaw_test(bag, y, rows, why)
    return _free_joint(bag, result.get("free", {}), rows)
