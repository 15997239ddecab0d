"""``calibrate --validate BAG ... --report DIR``: the held-out records against the twin before
and after calibration, as a report page.

``DIR/validation.html`` and per held-out bag ``validation_<slug>.png``: each measured channel
overlaid with the twin's prediction at the initial and at the calibrated parameters over a
window of the record (its last :data:`WINDOW_S` s: past the start's transient), and the
tables of the ``validation`` document (NRMSE before and after against the noise floor and the
limit, the identified modes' frequency errors). Written as ``vib-twin report`` writes its
pages: the same HTML and figure code, staged and moved in once whole (a failure leaves
nothing).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vib_twin.analysis.plots import render_figure
from vib_twin.analysis.report import ReportOutput, unique_slugs
from vib_twin.analysis.report_html import esc, figure_html, page, table
from vib_twin.analysis.report_model import FigureSpec, Line, Panel
from vib_twin.output_path import OutputWriteError, os_reason, staged_directory

if TYPE_CHECKING:
    from vib_twin.calibration.validate import HeldOut
    from vib_twin.config import ParameterValue

PAGE = "validation.html"
WINDOW_S = 2.0  # s of each record drawn (a window: the whole record's lines would be a band)
WINDOW_SAMPLES = 2000  # ... or this many samples where the record has no times


def _window(item: HeldOut) -> tuple[slice, np.ndarray, str]:
    n = int(np.asarray(item.record.measured).shape[0])
    time = item.time
    if time is None or time.size != n:
        start = max(0, n - WINDOW_SAMPLES)
        return slice(start, n), np.arange(start, n, dtype=float), "sample"
    start = int(np.searchsorted(time, time[-1] - WINDOW_S))
    return slice(start, n), np.asarray(time[start:], dtype=float), "time (s)"


def overlay_figure(
    item: HeldOut,
    before: Mapping[str, ParameterValue],
    after: Mapping[str, ParameterValue],
    name: str,
) -> FigureSpec:
    """One panel per measured channel: measured, before and after calibration."""
    window, x, xlabel = _window(item)
    measured = np.asarray(item.record.measured, dtype=float)[window]
    predicted = [np.asarray(item.record.predict(v), dtype=float)[window] for v in (before, after)]
    panels = tuple(
        Panel(
            channel,
            xlabel,
            channel.rsplit(" ", 1)[-1],
            (
                Line(x, measured[:, j], "measured"),
                Line(x, predicted[0][:, j], "twin before calibration"),
                Line(x, predicted[1][:, j], "twin after calibration"),
            ),
        )
        for j, channel in enumerate(item.record.channels)
    )
    span = f"{x[-1] - x[0]:.3g} s" if xlabel.startswith("time") else f"{x.size} samples"
    return FigureSpec(
        name,
        f"Held-out {item.name}",
        f"the last {span} of the record: measured, and the twin at the initial and at the "
        "calibrated parameters driven by the record's measured inputs",
        panels,
    )


def _verdict(ok: bool) -> str:
    return "pass" if ok else "FAIL"


def _bag_html(bag: Mapping[str, Any], src: str, fig: FigureSpec) -> list[str]:
    rows = [
        (
            name,
            f"{c['nrmse_before']:.4f}",
            f"{c['nrmse_after']:.4f}",
            f"{c['noise_floor']:.4f}",
            f"{c['limit']:.4f}",
            _verdict(c["pass_before"]),
            _verdict(c["pass"]),
            c["floor_source"],
        )
        for name, c in bag["channels"].items()
    ]
    out = [
        f"<h2>{esc(bag['bag'])}: {_verdict(bag['pass'])} "
        f"(before calibration: {_verdict(bag['pass_before'])})</h2>",
        table(
            (
                "channel",
                "NRMSE before",
                "NRMSE after",
                "noise floor",
                "limit",
                "before",
                "after",
                "floor from",
            ),
            rows,
            css_class="nrmse",
        ),  # fmt: skip
    ]
    modes = [
        (
            f"{m['identified_hz']:.4f}",
            f"{m['frequency_std_hz']:.2g}",
            f"{m['before_hz']:.4f}",
            f"{m['error_before_percent']:+.3f} %",
            f"{m['after_hz']:.4f}",
            f"{m['error_percent']:+.3f} %",
            f"{m['tolerance_percent']:.3g} %",
            _verdict(m["pass"]),
        )
        for m in bag["modes"]
    ]
    if modes:
        out.append(
            table(
                (
                    "identified (Hz)",
                    "σ (Hz)",
                    "before (Hz)",
                    "error before",
                    "after (Hz)",
                    "error after",
                    "tolerance",
                    "after",
                ),
                modes,
                css_class="modes",
            )  # fmt: skip
        )
    if "modes_note" in bag:
        out.append(f'<p class="note">{esc(bag["modes_note"])}</p>')
    out.append(figure_html(src, fig))
    return out


def validation_report(
    out: Path,
    held: Sequence[HeldOut],
    before: Mapping[str, ParameterValue],
    after: Mapping[str, ParameterValue],
    doc: Mapping[str, Any],
    system: str,
) -> ReportOutput:
    """Write the page of the ``validation`` document ``doc`` into ``out`` (checked by the
    caller before the fit, with ``check_directory(out, "--report")``)."""
    slugs = unique_slugs([Path(h.name) for h in held])
    figures = [
        overlay_figure(h, before, after, f"validation_{s}")
        for h, s in zip(held, slugs, strict=True)
    ]
    body = [
        f"<h1>{esc(system)}: calibrated twin against held-out records: "
        f"{_verdict(doc['pass'])}</h1>",
        f'<p class="meta">criterion: {esc(doc["criterion"])}; before calibration: '
        f"{_verdict(doc['pass_before'])}</p>",
    ]
    for bag, fig in zip(doc["bags"], figures, strict=True):
        body += _bag_html(bag, f"{fig.name}.png", fig)
    with staged_directory(out, "--report") as stage:
        for fig in figures:
            render_figure([fig], [fig.name], stage / f"{fig.name}.png")
        try:
            (stage / PAGE).write_text(page(f"vib_twin validation: {system}", body), "utf-8")
        except OSError as exc:
            raise OutputWriteError(f"cannot write {PAGE} ({os_reason(exc)})") from None
    pngs = tuple(out / f"{f.name}.png" for f in figures)
    return ReportOutput((out / PAGE,), pngs, out / PAGE)
