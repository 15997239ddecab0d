"""``vib-twin report`` and ``vib-twin compare``: HTML pages of runs and of two designs.

Layout of the output directory: per run ``<slug>.html`` and its figures ``<slug>_<figure>.png``
(relative links, same directory), ``index.html`` when several runs are reported;
``compare.html`` and ``compare_<figure>.png`` for a comparison. The PNGs are files rather
than base64 inside the HTML so that they can be reused as they are (slides, notes), the
pages stay small and readable, and the directory can be moved or archived as a whole.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.plots import render_figure
from vib_twin.analysis.report_content import load_run, run_slug
from vib_twin.analysis.report_html import compare_page, index_page, png_name, run_page

INDEX = "index.html"
COMPARE = "compare.html"


@dataclass(frozen=True)
class ReportOutput:
    """What a report wrote: the pages, the figures, and the page to open first."""

    pages: tuple[Path, ...]
    figures: tuple[Path, ...]
    main: Path


def prepare_out(out: Path) -> Path:
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise AnalysisError(f"--out {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(f"--out {out}: cannot create the directory: {exc}") from None
    return out


def unique_slugs(bags: Sequence[Path]) -> list[str]:
    """One file-name stem per bag; repeated bag names get _2, _3 ..."""
    slugs: list[str] = []
    for bag in bags:
        base = run_slug(Path(bag))
        slug, n = base, 1
        while slug in slugs or slug in ("index", "compare"):
            n += 1
            slug = f"{base}_{n}"
        slugs.append(slug)
    return slugs


def _write(path: Path, text: str) -> Path:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise AnalysisError(f"cannot write {path}: {exc}") from None
    return path


def report(bags: Sequence[Path], out: Path) -> ReportOutput:
    """One page per bag (plus an index if several) in ``out``."""
    if not bags:
        raise AnalysisError("report: give at least one bag")
    out = prepare_out(out)
    runs = [load_run(Path(b), slug) for b, slug in zip(bags, unique_slugs(bags), strict=True)]
    several = len(runs) > 1
    pages: list[Path] = []
    figures: list[Path] = []
    for run in runs:
        for fig in run.figures:
            figures.append(out / png_name(run.slug, fig))
            render_figure([fig], [run.slug], figures[-1])
        pages.append(_write(out / f"{run.slug}.html", run_page(run, INDEX if several else None)))
    main = pages[0]
    if several:
        main = _write(out / INDEX, index_page(runs))
        pages.append(main)
    return ReportOutput(tuple(pages), tuple(figures), main)


def compare(bag_a: Path, bag_b: Path, out: Path) -> ReportOutput:
    """``compare.html``: the two runs' plots overlaid and the deltas of the headline numbers."""
    out = prepare_out(out)
    slug_a, slug_b = unique_slugs([Path(bag_a), Path(bag_b)])
    a = load_run(Path(bag_a), slug_a)
    b = load_run(Path(bag_b), slug_b)
    if a.system != b.system:
        raise AnalysisError(
            f"compare: bag {bag_a} is a {a.system} run but bag {bag_b} is {b.system}; "
            "compare two runs of the same twin"
        )
    names_a = [f.name for f in a.figures]
    names_b = [f.name for f in b.figures]
    figures: list[Path] = []
    shown = []
    for fig_a in a.figures:
        if fig_a.name not in names_b:
            continue
        fig_b = b.figures[names_b.index(fig_a.name)]
        if len(fig_a.panels) != len(fig_b.panels):
            continue  # e.g. one run has a zero channel the other has not
        path = out / f"compare_{fig_a.name}.png"
        render_figure([fig_a, fig_b], [f"A: {slug_a}", f"B: {slug_b}"], path)
        figures.append(path)
        shown.append((path.name, fig_a))
    missing = sorted(set(names_a) ^ set(names_b))
    if not shown:
        raise AnalysisError(
            f"compare: bags {bag_a} and {bag_b} have no figure in common ({missing})"
        )
    page = _write(out / COMPARE, compare_page(a, b, (slug_a, slug_b), shown))
    return ReportOutput((page,), tuple(figures), page)
