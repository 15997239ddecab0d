"""The cab seat's run page: seat and cab IMUs, ISO 2631-1 metrics, exposure against
Directive 2002/44/EC (the numbers are ``analysis.cab_seat.analyze_bag``'s).

The only number derived here is the seat's VDV extrapolated to the 8 h day, with the same
assumption A(8) makes (the record represents the whole exposure).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vib_twin.analysis.cab_seat import CAB_IMU, SEAT_IMU
from vib_twin.analysis.iso2631 import (
    ACTION_VALUE_MS2,
    GRAVITY_MS2,
    LIMIT_VALUE_MS2,
    REFERENCE_DURATION_H,
    Weighting,
    apply_weighting,
    running_rms,
)
from vib_twin.analysis.report_model import (
    ANALYZE_REFUSED,
    FigureSpec,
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
    empty_panel,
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
from vib_twin.analysis.spectra import MIN_SEGMENT_SAMPLES
from vib_twin.bag.reader import Bag, ImuSeries

# Directive 2002/44/EC, Art. 3(b): whole-body daily exposure as vibration dose value.
VDV_ACTION = 9.1  # m/s^1.75
VDV_LIMIT = 21.0  # m/s^1.75
NEGLIGIBLE_RMS = 1e-9  # a channel below this (units of the signal) is left out of the PSD
PSD_MAX_HZ = 100.0  # the paper's band is 0-50 Hz; ISO 2631-1 weights up to 100 Hz
WEIGHTED_TITLE = "seat vertical acceleration, ISO 2631-1 Wk-weighted"
WEIGHTED_YLABEL = "weighted acceleration (m/s²)"
_VDV_REF = f"2002/44/EC action {VDV_ACTION:g} / limit {VDV_LIMIT:g} m/s^1.75"
_A8_REF = f"2002/44/EC action {ACTION_VALUE_MS2:g} / limit {LIMIT_VALUE_MS2:g} m/s²"
# the seat's headlines: key in the ISO 2631-1 metrics (vdv_8h: _vdv_8h's), label, unit, reference
_ISO_HEADLINES = (
    ("a_w", "seat a_w (ISO 2631-1, Wk)", "m/s²", ""),
    ("mtvv", "seat MTVV (1 s running r.m.s.)", "m/s²", ""),
    ("vdv", "seat VDV of the record", "m/s^1.75", ""),
    ("vdv_8h", "seat VDV extrapolated to 8 h (record × (8 h / T)^¼)", "m/s^1.75", _VDV_REF),
    ("crest_factor", "seat crest factor", "1", ""),
    ("a8", "seat A(8) (the record taken as the 8 h day)", "m/s²", _A8_REF),
    ("verdict", "A(8) verdict, EU 2002/44/EC", "", ""),
)


def _headlines(
    topics: dict[str, Any], iso: dict[str, Any] | None, duration: float
) -> list[Headline]:
    headlines: list[Headline] = []
    for topic, what in ((SEAT_IMU, "seat"), (CAB_IMU, "cab")):
        if topic in topics:
            headlines.append(
                Headline(
                    f"{what}_total_power_0_50hz",
                    f"{what} vertical acceleration, total power 0–50 Hz",
                    float(topics[topic]["linear_acceleration"]["z"]["total_power_0_50hz"]),
                    "(m/s²)²",
                    reference="paper Figs. 5–8 (objective: seat + cab)",
                )
            )
    if iso:
        values = {k: v if k == "verdict" else float(v) for k, v in iso.items()}
        values["vdv_8h"] = _vdv_8h(iso, duration)
        headlines += [
            Headline(k, label, values[k], unit, reference=ref)
            for k, label, unit, ref in _ISO_HEADLINES
        ]
    headlines.append(Headline("record_s", "record length", duration, "s"))
    return headlines


def _vdv_8h(iso: dict[str, Any], duration: float) -> float:
    """The record's VDV scaled to the 8 h day (VDV grows with the fourth root of time)."""
    to_8h: float = (REFERENCE_DURATION_H * 3600.0 / duration) ** 0.25
    return float(iso["vdv"]) * to_8h


def _weighted_panel(series: ImuSeries, a_w: float) -> Panel:
    """The seat's Wk-weighted vertical acceleration and its 1 s running r.m.s."""
    t = seconds(series.stamp_ns)
    fs = sample_rate(series.stamp_ns)
    z = series.linear_acceleration[:, 2]
    aw = apply_weighting(z - z.mean(), fs, Weighting.WK, start_at_rest=True)
    run = running_rms(aw, fs)
    return time_panel(
        WEIGHTED_TITLE,
        WEIGHTED_YLABEL,
        (Line(t, aw, "a_w(t)"), Line(t[t.size - run.size :], run, "running r.m.s. 1 s")),
        (Marker(a_w, f"a_w {a_w:.3g} m/s²", MarkerKind.MODEL, "y"),),
    )


def _angular_psd(cab: ImuSeries | None, markers: tuple[Marker, ...]) -> Panel:
    """The cab's roll and pitch acceleration PSD (a channel that stays zero left out)."""
    title, ylabel = "cab angular acceleration PSD", "PSD ((rad/s²)²/Hz)"
    if cab is None:
        return psd_panel(title, ylabel, (), markers, missing_topic(CAB_IMU))
    n = cab.stamp_ns.size
    fs = sample_rate(cab.stamp_ns)
    angular = (
        np.gradient(cab.angular_velocity, 1.0 / fs, axis=0) if n >= 2 else cab.angular_velocity
    )
    lines = tuple(
        psd_line(angular[:, i], fs, f"cab {name} acceleration", PSD_MAX_HZ)
        for i, name in enumerate(("roll", "pitch"))
        if n < MIN_SEGMENT_SAMPLES or float(np.sqrt(np.mean(angular[:, i] ** 2))) > NEGLIGIBLE_RMS
    )
    zero = "" if lines else "cab roll and pitch accelerations are zero (a symmetric or quiet run)"
    return psd_panel(title, ylabel, lines, markers, zero)


def _bar(
    title: str, ylabel: str, value: float, label: str, action: float, limit: float, note: str
) -> Panel:
    """One exposure value as a bar against its action and limit values (NaN: ``note``)."""
    return Panel(
        title,
        "",
        ylabel,
        (Line(np.zeros(1), np.array([value]), label),),
        (
            Marker(action, f"action {action:g}", MarkerKind.LIMIT, "y"),
            Marker(limit, f"limit {limit:g}", MarkerKind.LIMIT, "y"),
        ),
        kind=PanelKind.BAR,
        note=note,
    )


def _channel_table(topics: dict[str, Any]) -> Table:
    rows = tuple(
        (
            topic,
            f"{entry['sample_rate_hz']:.1f}",
            format_number(z["rms"]),
            format_number(z["total_power_0_50hz"]),
            ", ".join(f"{f:.2f}" for f in z["peak_frequencies_hz"]),
        )
        for topic, entry in topics.items()
        for z in (entry["linear_acceleration"]["z"],)
    )
    columns = ("topic", "rate (Hz)", "r.m.s. (m/s²)", "total power 0–50 Hz ((m/s²)²)")
    return Table("IMU channels (vertical)", (*columns, "spectral peaks (Hz)"), rows)


def _span(series: ImuSeries | None) -> float:
    """Seconds from the first sample to the last (NaN without samples)."""
    if series is None or series.stamp_ns.size == 0:
        return math.nan
    return float(seconds(series.stamp_ns)[-1])


def report(bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
    topics = result.get("topics", {})
    iso = result.get("seat_vertical_iso2631")
    info = bag.topics
    series = {t: bag.imu(t) for t in (SEAT_IMU, CAB_IMU) if info.get(t, ("", 0))[1]}
    duration = (
        float(topics[SEAT_IMU]["duration_s"])
        if SEAT_IMU in topics
        else _span(series.get(SEAT_IMU, series.get(CAB_IMU)))
    )
    no_iso = (
        refused(result, "ISO 2631-1 metrics")
        if ANALYZE_REFUSED in result
        else f"no ISO 2631-1 metrics: {missing_topic(SEAT_IMU)}"
    )
    notes = [] if iso or ANALYZE_REFUSED in result else [no_iso]
    no_imu = "" if series else missing_topic(f"{SEAT_IMU} or {CAB_IMU} message")
    acc_lines = tuple(
        Line(seconds(s.stamp_ns), s.linear_acceleration[:, 2] - GRAVITY_MS2, f"{t} z")
        for t, s in series.items()
    )
    weighted = (
        _weighted_panel(series[SEAT_IMU], float(iso["a_w"]))
        if SEAT_IMU in series and iso
        else empty_panel(WEIGHTED_TITLE, "time (s)", WEIGHTED_YLABEL, no_iso)
    )
    time_panels = (
        time_panel(
            "vertical acceleration (specific force − g)",
            "acceleration (m/s²)",
            acc_lines,
            (),
            no_imu,
        ),
        weighted,
    )
    markers = mode_markers(rows)
    psd_lines = tuple(
        psd_line(s.linear_acceleration[:, 2], sample_rate(s.stamp_ns), f"{t} z", PSD_MAX_HZ)
        for t, s in series.items()
    )
    psd_panels = (
        psd_panel(
            "vertical acceleration PSD (Welch, Hann, 50 % overlap)",
            "PSD ((m/s²)²/Hz)",
            psd_lines,
            markers,
            no_imu,
        ),
        _angular_psd(series.get(CAB_IMU), markers),
    )
    a8 = float(iso["a8"]) if iso else math.nan
    vdv_8h = _vdv_8h(iso, duration) if iso else math.nan
    why = "" if iso else no_iso
    figures = (
        time_figure("Seat and cab IMUs (REP-145, gravity removed).", time_panels),
        psd_figure(
            "Solid red lines: seed 000 Table 2 (measured); dotted grey: this model's modes.",
            psd_panels,
        ),
        FigureSpec(
            "exposure",
            "Whole-body exposure against Directive 2002/44/EC",
            "The record is taken as representative of the 8 h working day.",
            (
                _bar(
                    "daily exposure A(8)",
                    "A(8) (m/s²)",
                    a8,
                    "seat A(8)",
                    ACTION_VALUE_MS2,
                    LIMIT_VALUE_MS2,
                    why,
                ),
                _bar(
                    "vibration dose value, 8 h",
                    "VDV (m/s^1.75)",
                    vdv_8h,
                    "seat VDV 8 h",
                    VDV_ACTION,
                    VDV_LIMIT,
                    why,
                ),
            ),  # fmt: skip
        ),
    )
    return TwinReport(
        tuple(_headlines(topics, iso, duration)),
        figures,
        (_channel_table(topics),) if topics else (),
        tuple(notes),
    )
