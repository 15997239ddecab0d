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
from vib_twin.output_path import OutputWriteError, check_directory, os_reason, staged_directory

INDEX = "index.html"
COMPARE = "compare.html"


@dataclass(frozen=True)
class ReportOutput:
    """What a report wrote: the pages, the figures, and the page to open first."""

    pages: tuple[Path, ...]
    figures: tuple[Path, ...]
    main: Path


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


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise OutputWriteError(f"cannot write {path.name} ({os_reason(exc)})") from None


def report(bags: Sequence[Path], out: Path, system: str | None = None) -> ReportOutput:
    """One page per bag (plus an index if several) in ``out``: written beside it and moved
    in once every page and figure is (``staged_directory``): a failure leaves nothing.
    ``system``: the twin of field bags (no /vib_twin/config)."""
    if not bags:
        raise AnalysisError("report: give at least one bag")
    out = Path(out)
    check_directory(out, "--out")  # before reading a bag: a refusal costs nothing
    slugs = unique_slugs(bags)
    runs = [load_run(Path(b), slug, system) for b, slug in zip(bags, slugs, strict=True)]
    several = len(runs) > 1
    pages: list[str] = []
    figures: list[str] = []
    with staged_directory(out, "--out") as stage:
        for run in runs:
            for fig in (*run.figures, *(f for s in run.sections for f in s.figures)):
                figures.append(png_name(run.slug, fig))
                render_figure([fig], [run.slug], stage / figures[-1])
            pages.append(f"{run.slug}.html")
            _write(stage / pages[-1], run_page(run, INDEX if several else None))
        if several:
            pages.append(INDEX)
            _write(stage / INDEX, index_page(runs))
    main = INDEX if several else pages[0]
    return ReportOutput(tuple(out / p for p in pages), tuple(out / f for f in figures), out / main)


def compare(bag_a: Path, bag_b: Path, out: Path, system: str | None = None) -> ReportOutput:
    """``compare.html``: the two runs' plots overlaid and the deltas of the headline numbers."""
    out = Path(out)
    check_directory(out, "--out")
    slug_a, slug_b = unique_slugs([Path(bag_a), Path(bag_b)])
    a = load_run(Path(bag_a), slug_a, system, identification=False)
    b = load_run(Path(bag_b), slug_b, system, identification=False)
    if a.system != b.system:
        raise AnalysisError(
            f"compare: bag {bag_a} is a {a.system} run but bag {bag_b} is {b.system}; "
            "compare two runs of the same twin"
        )
    names_b = [f.name for f in b.figures]
    shown = []
    missing = [f"figure '{f.name}' only in A: {slug_a}" for f in a.figures if f.name not in names_b]
    missing += [
        f"figure '{f.name}' only in B: {slug_b}"
        for f in b.figures
        if f.name not in {g.name for g in a.figures}
    ]
    for fig_a in a.figures:
        if fig_a.name not in names_b:
            continue
        fig_b = b.figures[names_b.index(fig_a.name)]
        if len(fig_a.panels) != len(fig_b.panels):
            missing.append(f"figure '{fig_a.name}': the runs' panels differ; not overlaid")
            continue
        shown.append((f"compare_{fig_a.name}.png", fig_a, fig_b))
    if not shown:
        raise AnalysisError(
            f"compare: bags {bag_a} and {bag_b} have no figure in common ({'; '.join(missing)})"
        )
    with staged_directory(out, "--out") as stage:
        for name, fig_a, fig_b in shown:
            render_figure([fig_a, fig_b], [f"A: {slug_a}", f"B: {slug_b}"], stage / name)
        _write(stage / COMPARE, compare_page(a, b, (slug_a, slug_b), shown, missing))
    page = out / COMPARE
    return ReportOutput((page,), tuple(out / name for name, _, _ in shown), page)
