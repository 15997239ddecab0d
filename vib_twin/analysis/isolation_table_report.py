"""The isolation table's run page: excursions during the stage move, settling, vibration
criteria (the numbers are ``analysis.isolation_table.analyze_bag``'s)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vib_twin.analysis.isolation_table import BAND_WIDTH_CYCLES, STAGE_JOINTS, TABLE_JOINTS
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


VC_TITLE = "one-third-octave velocity"
VC_XLABEL = "band centre frequency (Hz)"
VC_YLABEL = "r.m.s. velocity (m/s)"
VC_F_HIGH_HZ = 80.0  # the VC curves' highest band
VC_MIN_RATE_HZ = 180.0  # twice the upper edge of the 80 Hz band


def _vc_line(fs: float, velocity: FloatArray, mask: NDArray[np.bool_], label: str) -> Line:
    """The worst axis's one-third-octave velocity of the samples in ``mask``, or why not."""
    n = int(mask.sum())
    duration = n / fs if n else 0.0
    if n < 16:
        return Line(np.zeros(0), np.zeros(0), label, f"{label}: {n} samples, too few for bands")
    if fs < VC_MIN_RATE_HZ:
        return Line(
            np.zeros(0),
            np.zeros(0),
            label,
            f"{label}: sampled at {fs:.4g} Hz, the {VC_F_HIGH_HZ:g} Hz band needs "
            f"{VC_MIN_RATE_HZ:g} Hz",
        )
    f_low = max(1.0, BAND_WIDTH_CYCLES / duration)
    if f_low > VC_F_HIGH_HZ:
        return Line(
            np.zeros(0),
            np.zeros(0),
            label,
            f"{label}: {duration:.3g} s, too short for one-third-octave bands "
            f"({BAND_WIDTH_CYCLES / VC_F_HIGH_HZ:.3g} s at least)",
        )
    spectra = [third_octave_velocity(velocity[mask, i], fs, f_low=f_low) for i in range(3)]
    worst = np.nanmax(np.vstack([s.rms for s in spectra]), axis=0)
    return Line(np.asarray(spectra[0].centre_hz), worst, label)


def _vc_figure(
    t: FloatArray | None,
    fs: float,
    velocity: FloatArray | None,
    move_end: float | None,
    settling: float | None,
    why: str,
) -> FigureSpec:
    """One-third-octave velocity during the move and after settling against the VC curves;
    ``why``: the reason there is no time or move end (then the panel is empty)."""
    lines: tuple[Line, ...] = ()
    if t is not None and velocity is not None and move_end is not None:
        after = "worst axis, after settling"
        lines = (
            _vc_line(fs, velocity, t <= move_end, "worst axis, during the move"),
            _vc_line(fs, velocity, t > move_end + settling, after)
            if settling is not None
            else Line(np.zeros(0), np.zeros(0), after, f"{after}: the table never settles"),
        )
    return FigureSpec(
        "vc",
        "Vibration criteria",
        "One-third-octave r.m.s. velocity, worst of x, y, z, against the VC curves.",
        (
            Panel(
                VC_TITLE,
                VC_XLABEL,
                VC_YLABEL,
                lines,
                tuple(Marker(v, k, MarkerKind.LIMIT, "y") for k, v in VC_CRITERIA.items()),
                logx=True,
                logy=True,
                note="" if lines else why,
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
    move_end = None if "move_end_s" not in result else float(result["move_end_s"])
    settle = result.get("settling_time_s")
    settling = None if settle is None else float(settle)
    no_move_end = refused(result, "stage-move end")
    events = [] if move_end is None else [Marker(move_end, "move ends", MarkerKind.EVENT)]
    if move_end is not None and settling is not None:
        events.append(Marker(move_end + settling, "settled", MarkerKind.EVENT))
    info = bag.topics
    t = velocity = None
    fs = math.nan
    if info.get(TABLE_JOINTS, ("", 0))[1]:
        table = bag.joint_states(TABLE_JOINTS)
        t, velocity, names = seconds(table.stamp_ns), table.velocity, table.names
        translation = tuple(Line(t, table.position[:, i] * 1e6, names[i]) for i in range(3))
        rotation = tuple(Line(t, table.position[:, i] * 1e6, names[i]) for i in range(3, 6))
        fs = sample_rate(table.stamp_ns)
        psd = tuple(psd_line(table.velocity[:, i], fs, names[i]) for i in range(3))
        no_table = ""
    else:
        translation = rotation = psd = ()
        no_table = missing_topic(TABLE_JOINTS)
    panels = [
        time_panel(
            "table translation (from the static equilibrium)",
            "displacement (µm)",
            translation,
            tuple(events),
            no_table,
        ),
        time_panel("table rotation", "angle (µrad)", rotation, tuple(events), no_table),
    ]
    stage_lines: tuple[Line, ...] = ()
    if info.get(STAGE_JOINTS, ("", 0))[1]:
        stage = bag.joint_states(STAGE_JOINTS)
        ts = seconds(stage.stamp_ns)
        stage_lines = tuple(Line(ts, stage.position[:, j], n) for j, n in enumerate(stage.names))
    panels.append(
        time_panel(
            "stage setpoint",
            "position (m)",
            stage_lines,
            tuple(events),
            "" if stage_lines else missing_topic(STAGE_JOINTS),
        )
    )
    figures = (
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
                    psd,
                    mode_markers(rows),
                    no_table,
                ),
            ),
        ),
        _vc_figure(t, fs, velocity, move_end, settling, no_table or no_move_end),
    )
    refusal = ANALYZE_REFUSED in result
    return TwinReport(
        () if refusal else tuple(_headlines(result)),
        figures,
        () if refusal else (_dof_table(result["dofs"]),),
    )
