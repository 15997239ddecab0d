"""From a bag to a ``RunContent``: recorded config, ``system.analyze``, modes, and what the
twin's report builder (``system.report``) makes of them.

The headline numbers are taken from ``system.analyze(bag)`` unchanged (the report shows
what ``vib-twin analyze`` computes); time histories and spectra are read from the bag again
for the plots. The model's modes are paired with the paper's by the one rule,
``systems.base.pair_with_reference``, as ``vib-twin modes`` pairs them.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.report_model import ANALYZE_REFUSED, ModeRow, RunContent, Section
from vib_twin.analysis.run import twin_of
from vib_twin.bag.errors import BagError
from vib_twin.bag.reader import Bag
from vib_twin.errors import VibTwinError
from vib_twin.models.modes import Mode
from vib_twin.ros_interface import CONFIG_TOPIC
from vib_twin.systems import get_system
from vib_twin.systems.base import ReferenceMode, TwinSystem, pair_with_reference


def run_slug(bag: Path) -> str:
    """File-name stem of a run's page: the bag's name, safe characters only."""
    name = bag.stem if bag.is_file() else Path(str(bag).rstrip("/")).name
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "run"


def load_config(bag: Bag, system: str | None = None) -> dict[str, Any]:
    """The recorded /vib_twin/config, or AnalysisError naming the bag. A field bag records
    none: ``system`` (``--system``) names its twin, run with the schema's defaults."""
    config, bag_path = bag.config, bag.path
    if config is None and system is not None:
        return {"system": twin_of(bag, system), "parameters": {}, "scenario": "field record"}
    if config is not None and system is not None:
        twin_of(bag, system)  # the two must agree
    if config is None:
        part = bag_path.is_file() and (bag_path.parent / "metadata.yaml").is_file()
        raise AnalysisError(
            f"bag {bag_path} has no {CONFIG_TOPIC} topic (or it is not a YAML mapping); "
            "cannot tell which twin made it or with which parameters"
            + (
                f" (a split bag records it in its first file: give the bag {bag_path.parent})"
                if part
                else " (a field bag: name its twin with --system)"
            )
        )
    for key in ("system", "parameters"):
        if key not in config:
            raise AnalysisError(f"bag {bag_path}: {CONFIG_TOPIC} has no '{key}' entry")
    if not isinstance(config["parameters"], dict):
        raise AnalysisError(f"bag {bag_path}: {CONFIG_TOPIC} 'parameters' is not a mapping")
    return config


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else value


def mode_rows(modes: list[Mode], reference: list[ReferenceMode]) -> tuple[ModeRow, ...]:
    """Every model mode; a paper mode is paired as ``vib-twin modes`` pairs it (the first
    oscillatory mode dominated by the same DOF); unmatched paper modes get a row of their own."""
    pairs = pair_with_reference(modes, reference)
    paired = {i: ref for ref, i in zip(reference, pairs, strict=True) if i is not None}
    rows = [
        ModeRow(
            number=i + 1,
            dominant=m.dominant,
            model_hz=_or_nan(m.frequency_hz),
            damped_hz=_or_nan(m.damped_frequency_hz),
            damping_ratio=_or_nan(m.damping_ratio),
            paper_label=paired[i].label if i in paired else "",
            paper_hz=paired[i].frequency_hz if i in paired else None,
            source=paired[i].source if i in paired else "",
            kind=m.kind.value,
            time_constant_s=_or_nan(m.time_constant_s),
        )
        for i, m in enumerate(modes)
    ]
    rows += [
        ModeRow(None, r.dominant, math.nan, math.nan, math.nan, r.label, r.frequency_hz, r.source)
        for r, i in zip(reference, pairs, strict=True)
        if i is None
    ]
    return tuple(rows)


def recorded_values(system: TwinSystem, bag: Path, parameters: dict[str, Any]) -> dict[str, Any]:
    """The run's parameters: the schema's defaults updated with the recorded ones."""
    try:
        return system.schema.validate(parameters, f"bag {bag}: {CONFIG_TOPIC}")
    except VibTwinError as exc:
        raise AnalysisError(f"bag {bag}: the recorded parameters are not valid: {exc}") from None


def analysis(system: TwinSystem, bag: Bag) -> dict[str, Any]:
    """``system.analyze(bag)``; if it refuses the record (too short, too quiet, some of
    the twin's topics not recorded), ``{ANALYZE_REFUSED: why}``: the page says why and
    still shows the plots. A bag that cannot be read stays an error."""
    try:
        return system.analyze(bag)
    except AnalysisError as exc:
        return {ANALYZE_REFUSED: str(exc)}
    except BagError as exc:
        recorded = bag.topics
        if all(spec.name in recorded for spec in system.topics()):
            raise  # every topic is there: the bag itself is at fault
        return {ANALYZE_REFUSED: str(exc)}


def load_run(
    path: Path, slug: str | None = None, system_name: str | None = None, identification: bool = True
) -> RunContent:
    """Read, analyse and prepare one bag for its page (``system_name``: a field bag's twin;
    ``identification``: with the section of the modes identified from the record)."""
    with Bag(Path(path)) as bag:
        config = load_config(bag, system_name)
        system = get_system(str(config["system"]))
        values = recorded_values(system, bag.path, config["parameters"])
        try:
            modes = system.modes(values)
        except VibTwinError as exc:
            raise AnalysisError(
                f"bag {bag.path}: modes of the recorded parameters: {exc}"
            ) from None
        rows = mode_rows(modes, system.reference_modes())
        result = analysis(system, bag)
        parts = system.report(bag, result, rows)
        sections: tuple[Section, ...] = ()
        if identification:
            from vib_twin.analysis.report_identification import identification_section

            sections = (identification_section(bag, system, values),)
        shown = ("system", "scenario", "parameters", "vib_twin_version")
        extra = {k: v for k, v in config.items() if k not in shown}
        notes = []
        if bag.cut_short:
            notes.append(
                f"This run was cut short ({bag.cut_short}): what it shows is what was recorded."
            )
        if ANALYZE_REFUSED in result:
            notes.append(
                f"vib-twin analyze refuses this record, so it has no headline numbers: "
                f"{result[ANALYZE_REFUSED]}. The plots show what was recorded."
            )
        return RunContent(
            bag=bag.path,
            slug=slug or run_slug(bag.path),
            system=system.name.value,
            scenario=str(config.get("scenario", "unknown")),
            version=str(config.get("vib_twin_version", "unknown")),
            parameters=dict(config["parameters"]),
            config_extra=extra,
            headlines=parts.headlines,
            modes=rows,
            figures=parts.figures,
            tables=parts.tables,
            notes=(*notes, *parts.notes),
            sections=sections,
        )
