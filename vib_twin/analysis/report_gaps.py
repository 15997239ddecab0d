"""What of a panel can be drawn, and why the rest cannot: one answer for the PNG (a text in
the axes) and the page (a note under the figure), so that a short or quiet record gets its
report with empty plots that say why, never a plotting error.

A line is drawn from its finite points (on a log axis: its points above zero); a histogram
needs a count, a bar a finite value. Whatever cannot be drawn is named with its reason.
"""

from __future__ import annotations

import numpy as np

from vib_twin.analysis.report_model import FigureSpec, FloatArray, Line, Panel, PanelKind


def plottable(panel: Panel, line: Line) -> tuple[FloatArray, FloatArray]:
    """The points of ``line`` that ``panel``'s axes can show (HIST and BAR: all or none)."""
    x, y = np.asarray(line.x, dtype=float), np.asarray(line.y, dtype=float)
    if panel.kind == PanelKind.HIST:
        drawable = y.size > 0 and np.all(np.isfinite(y)) and float(y.sum()) > 0
        return (x, y) if drawable else (x[:0], y[:0])
    if panel.kind == PanelKind.BAR:
        return (x, y) if y.size and np.isfinite(y[0]) else (x[:0], y[:0])
    keep = np.isfinite(x) & np.isfinite(y)
    if panel.logx:
        keep &= x > 0
    if panel.logy:
        keep &= y > 0
    return x[keep], y[keep]


def _why_not(panel: Panel, line: Line) -> str:
    """Why none of ``line`` can be drawn ('' if some of it can)."""
    if plottable(panel, line)[1].size:
        return ""
    y = np.asarray(line.y, dtype=float)
    if y.size == 0:
        return line.note or f"{line.label}: no samples"
    if panel.kind == PanelKind.HIST:
        return f"{line.label}: no cycle (the signal never turns back)"
    finite = y[np.isfinite(y)]
    if finite.size == 0:
        return f"{line.label}: no finite value"
    if panel.logy and not np.any(finite):
        return f"{line.label}: all values are zero: nothing on a log axis"
    if panel.logy:
        return f"{line.label}: no value above zero: nothing on a log axis"
    return f"{line.label}: nothing to draw on these axes"


def panel_notes(panel: Panel) -> tuple[str, ...]:
    """What the panel does not show and why, and what its builder noted; each once. A
    panel its builder says why it is empty needs no reason per line."""
    if panel.note and is_empty(panel):
        return (panel.note,)
    notes = [panel.note] if panel.note else []
    if not panel.lines and not notes:
        notes.append("nothing recorded for this panel")
    for line in panel.lines:
        for why in (line.note, _why_not(panel, line)):
            if why and why not in notes:
                notes.append(why)
    return tuple(notes)


def is_empty(panel: Panel) -> bool:
    """No line of the panel can be drawn."""
    return not any(plottable(panel, line)[1].size for line in panel.lines)


def figure_notes(fig: FigureSpec, run: str = "") -> list[str]:
    """Each panel's notes as the page lists them: 'panel title: note' (``run``: a prefix
    naming the run in a comparison)."""
    prefix = f"{run}: " if run else ""
    return [f"{prefix}{p.title}: {note}" for p in fig.panels for note in panel_notes(p)]
