"""HTML of the report pages: run page, index and comparison (no template engine, escaped).

Every headline value cell carries ``data-key`` and ``data-si`` (the SI value, repr) so a
reader (or a test) can take the exact number, while the text shows four significant digits
in the display unit.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from typing import Any

from vib_twin.analysis.report_gaps import figure_notes
from vib_twin.analysis.report_model import (
    NOT_AVAILABLE,
    FigureSpec,
    Headline,
    ModeRow,
    RunContent,
    Table,
    format_headline_value,
    format_number,
)

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1100px;
       color: #222; line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; margin-top: 1.6em;
     border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
th { background: #f2f2f2; }
figure { margin: 1em 0; } figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
.meta { color: #555; font-size: 0.95em; } .note { color: #8a4b00; }
.above { color: #b00000; font-weight: bold; } .below { color: #006000; }
details summary { cursor: pointer; }
"""


MODE_COLUMNS = ("mode", "dominant DOF", "kind", "model (Hz)", "damped (Hz)", "ζ",
                "time constant (s)", "paper mode", "paper (Hz)", "model − paper",
                "source")  # fmt: skip
COMPARE_MODE_COLUMNS = ("mode", "dominant DOF", "A (Hz)", "B (Hz)", "Δ (Hz)", "Δ %",
                        "paper mode", "paper (Hz)")  # fmt: skip


def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def page(title: str, body: Iterable[str]) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{esc(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def table(
    columns: Sequence[str], rows: Iterable[Sequence[str]], raw: bool = False, css_class: str = ""
) -> str:
    """A table; cells are escaped unless ``raw`` (then they are HTML ``<td>`` elements)."""
    head = "".join(f"<th>{esc(c)}</th>" for c in columns)
    body = []
    for row in rows:
        cells = "".join(row) if raw else "".join(f"<td>{esc(c)}</td>" for c in row)
        body.append(f"<tr>{cells}</tr>")
    cls = f' class="{esc(css_class)}"' if css_class else ""
    return f"<table{cls}><thead><tr>{head}</tr></thead><tbody>" + "".join(body) + "</tbody></table>"


def si_attr(h: Headline, key: str | None = None) -> str:
    value = h.value
    si = "" if value is None else (value if isinstance(value, str) else repr(float(value)))
    return f' data-key="{esc(key or h.key)}" data-si="{esc(si)}"'


def verdict_class(text: str) -> str:
    if text.startswith("above") or text.startswith("worse"):
        return "above"
    if text.startswith("below"):
        return "below"
    return ""


def headline_value_cell(h: Headline) -> str:
    text = format_headline_value(h)
    cls = "num" if isinstance(h.value, float) else verdict_class(text)
    return f'<td class="{cls}"{si_attr(h)}>{esc(text)}</td>'


def headline_table(headlines: Sequence[Headline]) -> str:
    if not headlines:
        return '<p class="note">No headline numbers (see the note below).</p>'
    rows = [
        (
            f"<td>{esc(h.label)}</td>",
            headline_value_cell(h),
            f"<td>{esc(h.display_unit)}</td>",
            f"<td>{esc(h.reference)}</td>",
        )
        for h in headlines
    ]
    return table(
        ("quantity", "value", "unit", "judged against"), rows, raw=True, css_class="headlines"
    )


def _finite(value: float | None, spec: str) -> str:
    """``value`` in format ``spec``; a dash if there is none or it is not finite."""
    return NOT_AVAILABLE if value is None or not math.isfinite(value) else format(value, spec)


def _hz(value: float | None) -> str:
    return _finite(value, ".3f")


def mode_table(rows: Sequence[ModeRow]) -> str:
    body = [
        (
            "" if r.number is None else str(r.number),
            r.dominant,
            r.kind or NOT_AVAILABLE,
            _hz(r.model_hz),
            _hz(r.damped_hz),
            _finite(r.damping_ratio, ".4g"),
            _finite(r.time_constant_s, ".4g"),
            r.paper_label or NOT_AVAILABLE,
            _hz(r.paper_hz),
            NOT_AVAILABLE if r.error_percent is None else f"{r.error_percent:+.1f} %",
            r.source,
        )
        for r in rows
    ]
    return table(MODE_COLUMNS, body, css_class="modes")


def figure_html(src: str, fig: FigureSpec, notes: Sequence[str] = ()) -> str:
    """The PNG ``src`` with the figure's title and caption, and below it what its panels
    do not show and why (``report_gaps.figure_notes``), as the PNG says it."""
    listed = "".join(f"<li>{esc(n)}</li>" for n in notes)
    return (
        f'<figure><img src="{esc(src)}" alt="{esc(fig.title)}">'
        f"<figcaption>{esc(fig.title)}. {esc(fig.caption)}"
        + (f'<ul class="note panel-notes">{listed}</ul>' if listed else "")
        + "</figcaption></figure>"
    )


def png_name(slug: str, fig: FigureSpec) -> str:
    return f"{slug}_{fig.name}.png"


def params_table(parameters: dict[str, Any]) -> str:
    return table(
        ("parameter", "value"),
        ((k, _param(v)) for k, v in sorted(parameters.items())),
        css_class="parameters",
    )


def _param(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_param(v) for v in value) + "]"
    return str(value)


def extra_tables(tables: Sequence[Table]) -> list[str]:
    return [f"<h3>{esc(t.title)}</h3>" + table(t.columns, t.rows) for t in tables]


def run_page(run: RunContent, index_link: str | None = None) -> str:
    body = [
        f"<h1>{esc(run.system)} / {esc(run.scenario)}</h1>",
        f'<p class="meta">bag <code>{esc(run.bag)}</code> · vib_twin {esc(run.version)}'
        + (f' · <a href="{esc(index_link)}">all runs</a>' if index_link else "")
        + "</p>",
        "<h2>Headline numbers</h2>",
        headline_table(run.headlines),
    ]
    body += [f'<p class="note">{esc(n)}</p>' for n in run.notes]
    body += extra_tables(run.tables)
    body.append("<h2>Modes against the paper</h2>")
    body.append(mode_table(run.modes))
    body.append("<h2>Plots</h2>")
    body += [figure_html(png_name(run.slug, f), f, figure_notes(f)) for f in run.figures]
    for s in run.sections:
        body.append(f'<h2 id="{esc(s.key)}">{esc(s.title)}</h2>')
        body += [f'<p class="note">{esc(n)}</p>' for n in s.notes]
        body += extra_tables(s.tables)
        body += [figure_html(png_name(run.slug, f), f, figure_notes(f)) for f in s.figures]
    body.append("<h2>What ran</h2>")
    body.append(
        f"<p>system <b>{esc(run.system)}</b>, scenario <b>{esc(run.scenario)}</b>; "
        f"the parameters recorded on <code>/vib_twin/config</code>:</p>"
    )
    body.append(
        "<details open><summary>parameters</summary>" + params_table(run.parameters) + "</details>"
    )
    for section, content in run.config_extra.items():
        if isinstance(content, dict):
            body.append(
                f"<details><summary>{esc(section)}</summary>" + params_table(content) + "</details>"
            )
        else:
            body.append(f"<p>{esc(section)}: {esc(content)}</p>")
    return page(f"vib_twin report: {run.system} / {run.scenario}", body)


def index_page(runs: Sequence[RunContent]) -> str:
    rows = []
    for run in runs:
        key = run.headlines[0] if run.headlines else None
        rows.append(
            (
                f'<td><a href="{esc(run.slug)}.html">{esc(run.slug)}</a></td>',
                f"<td>{esc(run.system)}</td>",
                f"<td>{esc(run.scenario)}</td>",
                f"<td><code>{esc(run.bag)}</code></td>",
                "<td>"
                + "<br>".join(
                    f"{esc(h.label)}: {esc(format_headline_value(h))} {esc(h.display_unit)}"
                    for h in run.headlines[:4]
                )
                + "</td>"
                if key
                else "<td></td>",
            )
        )
    body = [
        "<h1>vib_twin report</h1>",
        f'<p class="meta">{len(runs)} runs</p>',
        table(
            ("run", "system", "scenario", "bag", "headline numbers"),
            rows,
            raw=True,
            css_class="runs",
        ),
    ]
    return page("vib_twin report: all runs", body)


def _delta_cells(a: Headline | None, b: Headline | None) -> tuple[str, str]:
    """B − A of one headline (SI in data-si, shown in the display unit) and its % of |A|."""
    dash = f"<td>{NOT_AVAILABLE}</td>"
    if a is None or b is None:
        return dash, dash
    if isinstance(a.value, str | None) or isinstance(b.value, str | None):
        return f"<td>{'same' if a.value == b.value else 'changed'}</td>", dash
    diff = float(b.value) - float(a.value)
    cell = f'<td class="num" data-key="{esc(a.key)}" data-si='
    absolute = f'{cell}"{diff!r}">{esc(format_number(diff * a.scale))}</td>'
    if a.value == 0:
        return absolute, dash
    percent = 100.0 * diff / abs(float(a.value))
    return absolute, f'{cell}"{percent!r}">{percent:+.2f} %</td>'


def compare_page(
    a: RunContent,
    b: RunContent,
    labels: tuple[str, str],
    figure_names: Sequence[tuple[str, FigureSpec, FigureSpec]],
    missing: Sequence[str] = (),
) -> str:
    """``figure_names``: (PNG, run A's figure, run B's figure) of the overlaid figures;
    ``missing``: what the page says of the figures only one run has."""
    la, lb = labels
    keys = [h.key for h in a.headlines] + [h.key for h in b.headlines if a.headline(h.key) is None]
    rows = []
    for key in keys:
        ha, hb = a.headline(key), b.headline(key)
        ref = ha or hb
        assert ref is not None
        cell_a = headline_value_cell(ha) if ha else f"<td>{NOT_AVAILABLE}</td>"
        cell_b = headline_value_cell(hb) if hb else f"<td>{NOT_AVAILABLE}</td>"
        cell_a = cell_a.replace("data-key=", 'data-run="A" data-key=', 1)
        cell_b = cell_b.replace("data-key=", 'data-run="B" data-key=', 1)
        d_abs, d_pct = _delta_cells(ha, hb)
        d_abs = d_abs.replace("data-key=", 'data-delta="abs" data-key=', 1)
        d_pct = d_pct.replace("data-key=", 'data-delta="percent" data-key=', 1)
        rows.append(
            (
                f"<td>{esc(ref.label)}</td>",
                cell_a,
                cell_b,
                d_abs,
                d_pct,
                f"<td>{esc(ref.display_unit)}</td>",
            )
        )
    changed = sorted(
        k
        for k in set(a.parameters) | set(b.parameters)
        if a.parameters.get(k) != b.parameters.get(k)
    )
    param_rows = [
        (k, _param(a.parameters.get(k, NOT_AVAILABLE)), _param(b.parameters.get(k, NOT_AVAILABLE)))
        for k in changed
    ]
    mode_rows = []
    for ra, rb in zip(a.modes, b.modes, strict=False):
        dm = rb.model_hz - ra.model_hz
        pct = 100.0 * dm / ra.model_hz if math.isfinite(ra.model_hz) and ra.model_hz else math.nan
        mode_rows.append(
            (
                "" if ra.number is None else str(ra.number),
                ra.dominant,
                _hz(ra.model_hz),
                _hz(rb.model_hz),
                _hz(dm),
                NOT_AVAILABLE if not math.isfinite(pct) else f"{pct:+.2f} %",
                ra.paper_label or NOT_AVAILABLE,
                _hz(ra.paper_hz),
            )
        )
    body = [
        f"<h1>{esc(a.system)}: {esc(la)} against {esc(lb)}</h1>",
        table(
            ("", "bag", "scenario", "vib_twin"),
            [
                (f"A: {la}", str(a.bag), a.scenario, a.version),
                (f"B: {lb}", str(b.bag), b.scenario, b.version),
            ],
        ),
        "<h2>What differs</h2>",
        table(("parameter", f"A: {la}", f"B: {lb}"), param_rows, css_class="parameters")
        if param_rows
        else "<p>The recorded parameters are the same.</p>",
        "<h2>Headline numbers</h2>",
        "<p>Δ = B − A, in the display unit; % of |A|.</p>",
        table(
            ("quantity", f"A: {la}", f"B: {lb}", "Δ (B − A)", "Δ %", "unit"),
            rows,
            raw=True,
            css_class="deltas",
        ),
        "<h2>Modes</h2>",
        table(COMPARE_MODE_COLUMNS, mode_rows, css_class="modes"),
        "<h2>Plots (A solid, B dashed)</h2>",
    ]
    body += [
        figure_html(src, fa, figure_notes(fa, f"A: {la}") + figure_notes(fb, f"B: {lb}"))
        for src, fa, fb in figure_names
    ]
    body += [f'<p class="note">{esc(m)}</p>' for m in missing]
    return page(f"vib_twin comparison: {la} vs {lb}", body)
