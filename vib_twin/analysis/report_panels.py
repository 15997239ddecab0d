"""Pieces the twins' report builders share: time axes, spectra, mode markers, the two
figures every run page has (time histories, power spectral densities)."""

from __future__ import annotations

import math

import numpy as np

from vib_twin.analysis.report_model import (
    FigureSpec,
    FloatArray,
    Line,
    Marker,
    MarkerKind,
    ModeRow,
    Panel,
)
from vib_twin.analysis.spectra import welch_psd

PSD_F_MIN_HZ = 0.25  # lowest frequency drawn on the log axes (the Welch resolution)


def mode_markers(rows: tuple[ModeRow, ...]) -> tuple[Marker, ...]:
    """Paper frequencies (solid) and model frequencies (dotted) for spectra."""
    markers = [
        Marker(r.paper_hz, f"paper {r.paper_label} {r.paper_hz:g} Hz", MarkerKind.PAPER)
        for r in rows
        if r.paper_hz is not None
    ]
    markers += [
        Marker(r.model_hz, f"model {r.dominant} {r.model_hz:.3g} Hz", MarkerKind.MODEL)
        for r in rows
        if math.isfinite(r.model_hz) and r.model_hz > 0
    ]
    return tuple(markers)


def psd_line(signal: FloatArray, fs: float, label: str, f_max: float = math.inf) -> Line:
    psd = welch_psd(signal, fs)
    keep = (psd.frequency_hz >= PSD_F_MIN_HZ) & (psd.frequency_hz <= f_max)
    return Line(np.asarray(psd.frequency_hz[keep]), np.asarray(psd.psd[keep]), label)


def psd_panel(
    title: str, ylabel: str, lines: tuple[Line, ...], markers: tuple[Marker, ...]
) -> Panel:
    """A spectrum on log-log axes against frequency."""
    return Panel(title, "frequency (Hz)", ylabel, lines, markers, logx=True, logy=True)


def time_panel(
    title: str, ylabel: str, lines: tuple[Line, ...], markers: tuple[Marker, ...] = ()
) -> Panel:
    return Panel(title, "time (s)", ylabel, lines, markers)


def time_figure(caption: str, panels: tuple[Panel, ...]) -> FigureSpec:
    return FigureSpec("time", "Time histories", caption, panels)


def psd_figure(caption: str, panels: tuple[Panel, ...]) -> FigureSpec:
    return FigureSpec("psd", "Power spectral densities", caption, panels)
