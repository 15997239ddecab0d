"""The isolation table's run page: excursions during the stage move, settling, vibration
criteria (the numbers are ``analysis.isolation_table.analyze_bag``'s)."""

from __future__ import annotations

from typing import Any

import numpy as np

from vib_twin.analysis.isolation_table import BAND_WIDTH_CYCLES, STAGE_JOINTS, TABLE_JOINTS
from vib_twin.analysis.report_model import (
    FigureSpec,
    FloatArray,
    Headline,
    Line,
    Marker,
    MarkerKind,
    ModeRow,
    Panel,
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
from vib_twin.analysis.settling import VC_CRITERIA, third_octave_velocity
from vib_twin.bag.reader import Bag


def _headlines(result: dict[str, Any]) -> list[Headline]:
    settling = result["settling_time_s"]
    headlines = [
        Headline(
            "peak_horizontal_m",
            "table peak horizontal excursion during the move",
            float(result["peak_horizontal_m"]),
            "m",
            1e6,
            "µm",
            "paper: horizontal > vertical",
        ),
        Headline(
            "peak_vertical_m",
            "table peak vertical excursion during the move",
            float(result["peak_vertical_m"]),
            "m",
            1e6,
            "µm",
        ),
        Headline(
            "settling_time_s",
            "settling time after the move (±1 µm / ±1 µrad)",
            None if settling is None else float(settling),
            "s",
        ),
        Headline(
            "vc_class_during_move", "VC class during the move", str(result["vc_class_during_move"])
        ),
        Headline(
            "vc_class_after_settling",
            "VC class after settling",
            str(result["vc_class_after_settling"]),
        ),
        Headline("move_end_s", "the stage stops at", float(result["move_end_s"]), "s"),
    ]
    headlines += [
        Headline(
            f"{joint}_peak_acceleration",
            f"{joint} peak acceleration",
            float(s["peak_acceleration"]),
            "m/s²",
        )
        for joint, s in result.get("stage", {}).items()
    ]
    return headlines


def _vc_figure(
    t: FloatArray, velocity: FloatArray, move_end: float, settling: float | None
) -> FigureSpec | None:
    """One-third-octave velocity during the move and after settling against the VC curves;
    None if neither window is long and fast enough for the bands."""
    fs = median_rate(t)
    windows = [("during the move", t <= move_end)]
    if settling is not None:
        windows.append(("after settling", t > move_end + settling))
    vc_lines = []
    for label, mask in windows:
        if mask.sum() < 16:
            continue
        duration = mask.sum() / fs
        f_low = max(1.0, BAND_WIDTH_CYCLES / duration)
        if f_low > 80.0 or fs < 180.0:
            continue
        spectra = [third_octave_velocity(velocity[mask, i], fs, f_low=f_low) for i in range(3)]
        worst = np.nanmax(np.vstack([s.rms for s in spectra]), axis=0)
        vc_lines.append(Line(np.asarray(spectra[0].centre_hz), worst, f"worst axis, {label}"))
    if not vc_lines:
        return None
    return FigureSpec(
        "vc",
        "Vibration criteria",
        "One-third-octave r.m.s. velocity, worst of x, y, z, against the VC curves.",
        (
            Panel(
                "one-third-octave velocity",
                "band centre frequency (Hz)",
                "r.m.s. velocity (m/s)",
                tuple(vc_lines),
                tuple(Marker(v, k, MarkerKind.LIMIT, "y") for k, v in VC_CRITERIA.items()),
                logx=True,
                logy=True,
            ),
        ),
    )


def _dof_table(dofs: dict[str, Any]) -> Table:
    rows = []
    for name, d in dofs.items():
        unit = "µm" if d["unit"] == "m" else "µrad"
        settle = d["settling_time_s"]
        rows.append(
            (
                name,
                f"{format_number(d['peak_during_move'] * 1e6)} {unit}",
                "not reached" if settle is None else f"{format_number(settle)} s",
                f"{format_number(d['residual_amplitude'] * 1e6)} {unit}",
                f"{format_number(d['final_value'] * 1e6)} {unit}",
            )
        )
    return Table(
        "Per DOF",
        ("DOF", "peak during the move", "settling time", "residual amplitude", "final value"),
        tuple(rows),
    )


def report(bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
    move_end = float(result["move_end_s"])
    settling = None if result["settling_time_s"] is None else float(result["settling_time_s"])
    table = bag.joint_states(TABLE_JOINTS)
    t = seconds(table.stamp_ns)
    events = [Marker(move_end, "move ends", MarkerKind.EVENT)]
    if settling is not None:
        events.append(Marker(move_end + settling, "settled", MarkerKind.EVENT))
    names = table.names
    panels = [
        time_panel(
            "table translation (from the static equilibrium)",
            "displacement (µm)",
            tuple(Line(t, table.position[:, i] * 1e6, names[i]) for i in range(3)),
            tuple(events),
        ),
        time_panel(
            "table rotation",
            "angle (µrad)",
            tuple(Line(t, table.position[:, i] * 1e6, names[i]) for i in range(3, 6)),
            tuple(events),
        ),
    ]
    if bag.topics.get(STAGE_JOINTS):
        stage = bag.joint_states(STAGE_JOINTS)
        ts = seconds(stage.stamp_ns)
        panels.append(
            time_panel(
                "stage setpoint",
                "position (m)",
                tuple(Line(ts, stage.position[:, j], n) for j, n in enumerate(stage.names)),
                tuple(events),
            )
        )
    fs = median_rate(t)
    figures = [
        time_figure(
            "Table DOFs at its centre of gravity; dash-dot: "
            "the move ends and the table is settled.",
            tuple(panels),
        ),
        psd_figure(
            "Table velocity; dotted grey: this model's modes (stage stopped). Seed 001 states "
            "no natural frequencies.",
            (
                psd_panel(
                    "table translational velocity PSD",
                    "PSD ((m/s)²/Hz)",
                    tuple(psd_line(table.velocity[:, i], fs, names[i]) for i in range(3)),
                    mode_markers(rows),
                ),
            ),
        ),
    ]
    vc = _vc_figure(t, table.velocity, move_end, settling)
    if vc is not None:
        figures.append(vc)
    return TwinReport(tuple(_headlines(result)), tuple(figures), (_dof_table(result["dofs"]),))
