"""Figures (matplotlib, Agg: no display needed), labelled with SI units."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.report_gaps import is_empty, panel_notes, plottable
from vib_twin.analysis.report_model import FigureSpec, Marker, MarkerKind, Panel, PanelKind
from vib_twin.models.linear import FloatArray
from vib_twin.output_path import OutputWriteError, os_reason
from vib_twin.stopping import STOP


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path, dpi: int, failed: str) -> None:
    """Write ``fig`` and close it; OutputWriteError ``failed (reason)`` if it cannot be
    written (the path was checked before: this is a fault such as a full disk, exit 1)."""
    try:
        with STOP.held():  # a signal waits for the whole file: never half a PNG left
            fig.savefig(path, dpi=dpi)
    except OSError as exc:
        raise OutputWriteError(f"{failed} ({os_reason(exc)})") from None
    finally:
        _pyplot().close(fig)


def restoring_moment_figure(
    angle_deg: FloatArray, yaw_moment: FloatArray, pitch_moment: FloatArray, path: Path
) -> None:
    """Seed 002 Figs. 5-6: pressure moment about yaw and about pitch against the angle."""
    if path.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise AnalysisError(f"--plot {path}: the file must end in .png, .svg or .pdf")
    fig, axes = _pyplot().subplots(1, 2, figsize=(10, 4), sharey=True, constrained_layout=True)
    for ax, moment, what, fig_no in (
        (axes[0], yaw_moment, "yaw angle phi", 5),
        (axes[1], pitch_moment, "pitch angle theta", 6),
    ):
        ax.plot(angle_deg, np.asarray(moment) * 1e-3, "o-", ms=3)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_xlabel(f"{what} (deg)")
        ax.set_title(f"pressure restoring moment (seed 002 Fig. {fig_no})")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("moment (kN m)")
    _save(fig, path, 120, f"--plot {path}: cannot write the figure")


# --------------------------------------------------------------------------- report figures

RUN_STYLES = ("-", "--", ":", "-.")
PLOT_POINTS = 4000  # per line: a 1000-pixel-wide axis shows no more
MARKER_STYLES = {
    "paper": {"color": "tab:red", "ls": "-", "lw": 1.2, "alpha": 0.8},
    "model": {"color": "0.35", "ls": ":", "lw": 1.0, "alpha": 0.9},
    "limit": {"color": "tab:orange", "ls": "--", "lw": 1.2, "alpha": 0.9},
    "event": {"color": "k", "ls": "-.", "lw": 0.9, "alpha": 0.7},
}


def render_figure(
    specs: Sequence[FigureSpec], run_labels: Sequence[str], path: Path, dpi: int = 100
) -> None:
    """Draw one figure to ``path`` (PNG): ``specs`` holds the same figure of one or more runs,
    overlaid panel by panel (run k in line style RUN_STYLES[k]); markers drawn once each."""
    n_panels = len(specs[0].panels)
    if any(len(s.panels) != n_panels for s in specs):
        raise AnalysisError(f"{path}: the runs' '{specs[0].name}' figures differ in panels")
    overlay = len(specs) > 1
    fig, axes = _pyplot().subplots(
        n_panels, 1, figsize=(10.0, 1.2 + 2.9 * n_panels), squeeze=False, layout="constrained"
    )
    for p in range(n_panels):
        _draw_panel(axes[p, 0], [s.panels[p] for s in specs], run_labels, overlay)
    fig.suptitle(specs[0].title, fontsize=13)
    _save(fig, path, dpi, f"cannot write the figure {path.name}")


def envelope(
    x: FloatArray, y: FloatArray, max_points: int = PLOT_POINTS
) -> tuple[FloatArray, FloatArray]:
    """At most ~``max_points`` points that draw like the whole line: per bucket of samples
    its minimum and maximum in time order, so no peak is lost (and drawing stays fast)."""
    n = x.size
    if n <= max_points:
        return x, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(int)
    idx = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        seg = y[lo:hi]
        a, b = lo + int(np.argmin(seg)), lo + int(np.argmax(seg))
        idx += [a, b] if a <= b else [b, a]
    keep = np.asarray(idx)
    return x[keep], y[keep]


def _draw_panel(ax: Any, panels: Sequence[Panel], run_labels: Sequence[str], overlay: bool) -> None:
    first = panels[0]
    ax.set_title(first.title, fontsize=11)
    ax.set_xlabel(first.xlabel)
    ax.set_ylabel(first.ylabel)
    notes = [
        f"{run}: {note}" if overlay else note
        for panel, run in zip(panels, run_labels, strict=True)
        for note in panel_notes(panel)
    ]
    if all(is_empty(p) for p in panels):
        # no log scale, no markers: matplotlib cannot place them on axes without data
        ax.set_xticks([])
        ax.set_yticks([])
        ax.text(0.5, 0.5, _wrapped(notes), transform=ax.transAxes, ha="center", va="center",
                fontsize=9, color="0.25")  # fmt: skip
        return
    for k, (panel, run) in enumerate(zip(panels, run_labels, strict=True)):
        _draw_lines(ax, panel, k, run if overlay else "", len(panels))
    if first.logx:
        ax.set_xscale("log")
    if first.logy:
        ax.set_yscale("log")
    if first.kind in (PanelKind.LINE, PanelKind.SCATTER):
        ax.autoscale(enable=True, axis="both", tight=first.logx or None)
    if first.kind == PanelKind.HIST:
        lo, hi = ax.get_xlim()
        values = [m.value for p in panels for m in p.markers if m.axis == "x"]
        if values:
            ax.set_xlim(min(lo, *values), max(hi, max(values) * 1.03))
    seen: set[tuple[str, float, str]] = set()
    for panel in panels:
        for marker in panel.markers:
            key = (marker.axis, round(marker.value, 9), marker.label)
            if key not in seen:
                seen.add(key)
                _draw_marker(ax, marker)
    ax.grid(True, which="both" if first.logx or first.logy else "major", alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(fontsize=8, loc="best")
    if notes:  # what is not drawn, or drawn with a caveat, in the corner
        box = {"facecolor": "white", "alpha": 0.8, "lw": 0}
        ax.text(0.01, 0.99, _wrapped(notes, 110), transform=ax.transAxes, ha="left", va="top",
                fontsize=7, color="0.3", bbox=box)  # fmt: skip


def _wrapped(notes: Sequence[str], width: int = 80) -> str:
    return "\n".join(textwrap.fill(n, width) for n in notes)


def _draw_lines(ax: Any, panel: Panel, k: int, run: str, n_runs: int) -> None:
    """Run ``k``'s lines of ``panel``, those that can be drawn (``report_gaps.plottable``)."""
    suffix = f" ({run})" if run else ""
    overlay = bool(run)
    style = RUN_STYLES[k % len(RUN_STYLES)]
    if panel.kind == PanelKind.BAR:
        width = min(0.5, 0.8 / n_runs)
        for i, line in enumerate(panel.lines):
            if not plottable(panel, line)[1].size:
                continue
            pos = i - 0.4 + width * (k + 0.5) if overlay else float(i)
            value = float(line.y[0])
            ax.bar([pos], [value], width=width * 0.9, color=f"C{k}", label=run or None)
            ax.annotate(f"{value:.3g}", (pos, value), ha="center", va="bottom", fontsize=9)
        ax.set_xticks(range(len(panel.lines)), [ln.label for ln in panel.lines])
        ax.set_xlim(-0.8, len(panel.lines) - 0.2)
        return
    for i, line in enumerate(panel.lines):
        x, y = plottable(panel, line)
        if not y.size:
            continue
        if panel.kind == PanelKind.HIST:
            ax.stairs(
                y,
                x,
                color=f"C{k if overlay else i}",
                fill=not overlay,
                alpha=0.55 if not overlay else 1.0,
                ls=style,
                label=line.label + suffix,
            )
        elif panel.kind == PanelKind.SCATTER:
            filled = {"mfc": f"C{i}"} if i else {"mfc": "none"}
            ax.plot(x, y, ls="none", marker="o", ms=3.5, color=f"C{i}", label=line.label + suffix,
                    **filled)  # fmt: skip
        else:
            xs, ys = envelope(x, y)
            ax.plot(xs, ys, ls=style, lw=1.0, color=f"C{i}", label=line.label + suffix)


def _draw_marker(ax: Any, marker: Marker) -> None:
    """A reference line with its label, if it falls inside the panel's data range."""
    style = MARKER_STYLES[marker.kind.value]
    lo, hi = ax.get_xlim() if marker.axis == "x" else ax.get_ylim()
    if marker.axis == "y" and not lo <= marker.value <= hi:
        # a threshold away from the data is still worth seeing (e.g. the A(8) limit)
        if ax.get_yscale() == "log":
            if marker.value > 0:
                ax.set_ylim(min(lo, marker.value / 1.5), max(hi, marker.value * 1.5))
        else:
            pad = 0.05 * (max(hi, marker.value) - min(lo, marker.value))
            ax.set_ylim(min(lo, marker.value - pad), max(hi, marker.value + pad))
        lo, hi = ax.get_ylim()
    if not lo <= marker.value <= hi:
        return
    label = {"ha": "right", "fontsize": 7, "color": style["color"]}
    if marker.axis == "x":
        ax.axvline(marker.value, **style)
        # paper values labelled from the top, the model's from the bottom: no overlap
        top = marker.kind != MarkerKind.MODEL
        xy, xycoords = (marker.value, 0.99 if top else 0.01), ("data", "axes fraction")
        label |= {"rotation": 90, "va": "top" if top else "bottom"}
    else:
        ax.axhline(marker.value, **style)
        xy, xycoords = (1.0, marker.value), ("axes fraction", "data")
        label["va"] = "bottom"
    ax.annotate(marker.label, xy, xycoords=xycoords, **label)
