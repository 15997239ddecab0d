"""Plain data of a report: what a run page shows, independent of HTML and matplotlib.

A run becomes a ``RunContent``: headline numbers (SI values with a display scale), the
modal table against the paper, extra tables, and figure specifications (``FigureSpec``:
panels of lines and reference markers) that ``plots.render_figure`` draws, alone for a run
page or overlaid for a comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
NOT_AVAILABLE = "—"
# key of the result a report builder gets when ``analyze`` refused the record: its reason
ANALYZE_REFUSED = "analyze_refused"


class PanelKind(StrEnum):
    LINE = "line"  # y against x, one curve per Line
    HIST = "hist"  # Line.x: bin edges (n + 1), Line.y: counts (n)
    BAR = "bar"  # one bar per Line (Line.y[0]); Line.label names the bar
    SCATTER = "scatter"  # points, not joined (a stabilisation diagram)


class MarkerKind(StrEnum):
    PAPER = "paper"  # a value the seed paper states
    MODEL = "model"  # a value of the model (e.g. natural frequency)
    LIMIT = "limit"  # a standard's or directive's threshold
    EVENT = "event"  # an instant of the run (move ends, settled)


@dataclass(frozen=True, eq=False)
class Line:
    """One curve; ``note``: what the builder knows of it that the plot must say (why it
    is empty, the resolution a short record allowed)."""

    x: FloatArray
    y: FloatArray
    label: str
    note: str = ""


@dataclass(frozen=True)
class Marker:
    """A reference value drawn as a line across a panel (``axis`` 'x': vertical)."""

    value: float
    label: str
    kind: MarkerKind
    axis: str = "x"


@dataclass(frozen=True)
class Panel:
    """One axes; ``note``: why it is empty or what it lacks, as the builder knows it (a
    topic not in the bag, a number ``analyze`` could not give)."""

    title: str
    xlabel: str
    ylabel: str
    lines: tuple[Line, ...]
    markers: tuple[Marker, ...] = ()
    logx: bool = False
    logy: bool = False
    kind: PanelKind = PanelKind.LINE
    note: str = ""


@dataclass(frozen=True)
class FigureSpec:
    """One PNG: ``name`` is the file-name stem (unique within a run)."""

    name: str
    title: str
    caption: str
    panels: tuple[Panel, ...]


@dataclass(frozen=True)
class Headline:
    """A headline number: ``value`` in SI ``unit``; shown as value * scale in ``display``.

    ``value`` None means "not reached" (e.g. a table that never settles); a str value is a
    verdict or class. ``reference`` names the paper's or the standard's value to judge by.
    """

    key: str
    label: str
    value: float | str | None
    unit: str = ""
    scale: float = 1.0
    display: str = ""  # display unit; empty: the SI unit
    reference: str = ""

    @property
    def display_unit(self) -> str:
        return self.display or self.unit


@dataclass(frozen=True)
class ModeRow:
    """One row of the modal table: a model mode and, when the paper gives it, its value.

    A real eigenvalue has NaN frequencies and damping ratio, and its time constant instead.
    """

    number: int | None  # model mode number (1-based); None: a paper mode with no model match
    dominant: str
    model_hz: float
    damped_hz: float
    damping_ratio: float
    paper_label: str = ""
    paper_hz: float | None = None
    source: str = ""
    kind: str = ""  # ModeKind value; "" for a paper mode with no model match
    time_constant_s: float = math.nan  # e-folding time of decay or growth; NaN: none

    @property
    def error_percent(self) -> float | None:
        if self.paper_hz is None or not math.isfinite(self.model_hz):
            return None
        return 100.0 * (self.model_hz - self.paper_hz) / self.paper_hz


@dataclass(frozen=True)
class Table:
    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Section:
    """A titled part of a run page after its plots, with its own figures, tables and notes
    (the identification of the record: ``report_identification``)."""

    key: str  # the heading's id; unique within a run
    title: str
    figures: tuple[FigureSpec, ...]
    tables: tuple[Table, ...] = ()
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class TwinReport:
    """What a twin's report builder (``TwinSystem.report``) puts on a run page."""

    headlines: tuple[Headline, ...]
    figures: tuple[FigureSpec, ...]
    tables: tuple[Table, ...] = ()
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunContent:
    """Everything a run page shows."""

    bag: Path
    slug: str  # file-name stem of the page and its figures
    system: str
    scenario: str
    version: str
    parameters: dict[str, Any]
    config_extra: dict[str, Any]  # other sections of the recorded config (e.g. controller)
    headlines: tuple[Headline, ...]
    modes: tuple[ModeRow, ...]
    figures: tuple[FigureSpec, ...]
    tables: tuple[Table, ...] = ()
    notes: tuple[str, ...] = ()
    sections: tuple[Section, ...] = ()

    def headline(self, key: str) -> Headline | None:
        return next((h for h in self.headlines if h.key == key), None)


def format_number(value: float, digits: int = 4) -> str:
    """Four significant digits; non-finite values as a dash."""
    if not math.isfinite(value):
        return NOT_AVAILABLE
    return f"{value:.{digits}g}"


def format_headline_value(h: Headline) -> str:
    """The headline's value as shown (without unit)."""
    if h.value is None:
        return "not reached"
    if isinstance(h.value, str):
        return h.value
    return format_number(h.value * h.scale)
