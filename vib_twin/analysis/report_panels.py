"""Pieces the twins' report builders share: time axes, spectra, mode markers, the two
figures every run page has (time histories, power spectral densities)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vib_twin.analysis.report_model import (
    ANALYZE_REFUSED,
    FigureSpec,
    FloatArray,
    Line,
    Marker,
    MarkerKind,
    ModeRow,
    Panel,
)
from vib_twin.analysis.spectra import MIN_SEGMENT_SAMPLES, welch_psd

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


def sample_rate(stamp_ns: NDArray[np.int64]) -> float:
    """Sampling rate (Hz) from the median step of the stamps, in whole nanoseconds as
    ``analyze`` takes it (a step in float seconds makes 400 Hz 399.99999..., below a 400 Hz
    minimum); NaN for fewer than two samples (a record of one message has none)."""
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    return 1e9 / float(np.median(np.diff(stamps))) if stamps.size >= 2 else math.nan


def record_text(n: int, fs: float) -> str:
    """'record 3 s': ``n`` samples at ``fs`` ('record' alone without a rate)."""
    return f"record {n / fs:.3g} s" if math.isfinite(fs) and fs > 0 else "record"


def psd_line(signal: FloatArray, fs: float, label: str, f_max: float = math.inf) -> Line:
    """The Welch PSD drawn on the spectra: 0.25 Hz resolution when the record holds a
    segment of 1 / 0.25 Hz; a shorter one is one Hann segment of the whole record (no
    sample left out, a coarser resolution, said in the note); too few samples: no line."""
    n = int(np.asarray(signal).size)
    if n < MIN_SEGMENT_SAMPLES or not math.isfinite(fs):
        return Line(
            np.zeros(0),
            np.zeros(0),
            label,
            f"{record_text(n, fs)}: {n} samples, too few for a PSD "
            f"({MIN_SEGMENT_SAMPLES} at least)",
        )
    psd = welch_psd(signal, fs)  # a record shorter than 1 / resolution: one whole segment
    note = ""
    if psd.nperseg == n and n < math.ceil(fs / PSD_F_MIN_HZ - 1e-9):
        note = (
            f"{record_text(n, fs)}: too short for a PSD at {PSD_F_MIN_HZ:g} Hz resolution "
            f"({1 / PSD_F_MIN_HZ:g} s); one segment of the whole record, "
            f"{psd.resolution_hz:.3g} Hz"
        )
    keep = (psd.frequency_hz >= PSD_F_MIN_HZ) & (psd.frequency_hz <= f_max)
    return Line(np.asarray(psd.frequency_hz[keep]), np.asarray(psd.psd[keep]), label, note)


def empty_panel(title: str, xlabel: str, ylabel: str, why: str) -> Panel:
    """A panel drawn empty, saying ``why``."""
    return Panel(title, xlabel, ylabel, (), note=why)


def missing_topic(topic: str) -> str:
    return f"no {topic} in the bag"


def refused(result: dict[str, Any], what: str) -> str:
    """Why ``analyze`` gave no ``what``: its refusal, if it refused the record."""
    reason = result.get(ANALYZE_REFUSED)
    return f"no {what}: {reason}" if reason else f"no {what} in the analysis"


def psd_panel(
    title: str, ylabel: str, lines: tuple[Line, ...], markers: tuple[Marker, ...], note: str = ""
) -> Panel:
    """A spectrum on log-log axes against frequency."""
    return Panel(title, "frequency (Hz)", ylabel, lines, markers, logx=True, logy=True, note=note)


def time_panel(
    title: str,
    ylabel: str,
    lines: tuple[Line, ...],
    markers: tuple[Marker, ...] = (),
    note: str = "",
) -> Panel:
    return Panel(title, "time (s)", ylabel, lines, markers, note=note)


def time_figure(caption: str, panels: tuple[Panel, ...]) -> FigureSpec:
    return FigureSpec("time", "Time histories", caption, panels)


def psd_figure(caption: str, panels: tuple[Panel, ...]) -> FigureSpec:
    return FigureSpec("psd", "Power spectral densities", caption, panels)
