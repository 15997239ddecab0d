"""``vib-twin calibrate SYSTEM (--modes FILE | --bag BAG ...) --param P ...``: the fit, its
words, its --out file."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vib_twin.config import ParameterValue

if TYPE_CHECKING:
    from vib_twin.systems import TwinSystem


def calibrate(
    system: TwinSystem,
    values: Mapping[str, ParameterValue],
    modes_file: Path,
    params: Sequence[str],
    out: Path | None,
    validate_bags: Sequence[Path] = (),
    report: Path | None = None,
) -> tuple[dict[str, Any], str]:
    """The fit's document and its text; ``out`` (checked before the fit) gets the params
    file of every parameter, the fitted ones merged in; ``validate_bags``: held-out records
    the twin is run against before and after (:mod:`vib_twin.calibration.validate`);
    ``report``: the directory of their page (:mod:`vib_twin.analysis.report_validation`)."""
    from vib_twin.calibration.groups import parse_groups
    from vib_twin.calibration.measured_modes import read_modes
    from vib_twin.calibration.modal_fit import ModalData, ModalFit
    from vib_twin.calibration.validate import read_held_out, validate, validation_text
    from vib_twin.output_path import check_file

    groups = parse_groups(params, system.schema.specs, values)
    data = ModalData(tuple(read_modes(modes_file)))
    if out is not None:
        check_file(out, "--out")
    check_report(report, validate_bags)
    held = read_held_out(system.name.value, values, validate_bags, record_reader(system.name.value))
    fit = ModalFit(system.modes, values, groups, data, modes_file)
    doc = {"system": system.name.value} | fit.run()
    text = text_of(doc)
    if held:
        doc["validation"] = validate(held, values, fit.fitted_values, system.modes)
        text += "\n" + validation_text(doc["validation"])
        _write_report(report, held, values, fit.fitted_values, doc, system.name.value)
    if out is not None:
        _write_out(system, out, str(modes_file), params, fit.fitted_values)
    return doc, text


def check_report(report: Path | None, validate_bags: Sequence[Path]) -> None:
    """``--report DIR`` is the page of ``--validate``'s bags: refused without them, or where
    the directory cannot be written (before the fit: a refusal costs nothing)."""
    from vib_twin.errors import ConfigError
    from vib_twin.output_path import check_directory

    if report is None:
        return
    if not validate_bags:
        raise ConfigError(
            f"--report {report}: the page of --validate's held-out bags; give --validate BAG"
        )
    check_directory(report, "--report")


def _write_report(
    report: Path | None,
    held: Sequence[Any],
    before: Mapping[str, ParameterValue],
    after: Mapping[str, ParameterValue],
    doc: dict[str, Any],
    system: str,
) -> None:
    if report is None:
        return
    from vib_twin.analysis.report_validation import validation_report

    page = validation_report(report, held, before, after, doc["validation"], system).main
    doc["validation"]["report"] = str(page)


def _write_out(
    system: TwinSystem,
    out: Path,
    source: str,
    params: Sequence[str],
    values: Mapping[str, ParameterValue],
) -> None:
    from vib_twin.calibration.params_out import params_document, write_params

    header = (
        f"# {system.node_name} parameters calibrated by vib-twin calibrate from "
        f"{source} ({', '.join(params)}); every other parameter as it was set\n"
    )
    write_params(out, header, params_document(system.node_name, system.companion_nodes, values))


# per twin: the module and function reading a bag's record, (bag, values) -> RecordModel
RECORD_READERS = {
    "cab_seat": ("vib_twin.calibration.cab_record", "read_cab_record"),
    "isolation_table": ("vib_twin.calibration.table_record", "read_table_record"),
    "reflexion_joint": ("vib_twin.calibration.joint_record", "read_joint_record"),
}


def record_reader(system: str) -> Callable[..., Any]:
    """The twin's reader of a bag's record, (bag, values) -> RecordModel."""
    module, name = RECORD_READERS[system]
    return getattr(importlib.import_module(module), name)  # type: ignore[no-any-return]


def calibrate_bags(
    system: TwinSystem,
    values: Mapping[str, ParameterValue],
    bags: Sequence[Path],
    params: Sequence[str],
    out: Path | None,
    bootstrap: int,
    backend: str,
    jobs: int | None,
    scheduler: str | None,
    validate_bags: Sequence[Path] = (),
    report: Path | None = None,
) -> tuple[dict[str, Any], str]:
    """The time-history fit of ``params`` to the bags (their inputs drive the model, the
    residual is on their outputs), started from ``values`` (the command's parameter set:
    defaults, --config, --set), not from what a simulated bag recorded (the hidden truth
    there; a field bag records nothing)."""
    from vib_twin.bag.errors import BagError
    from vib_twin.bag.reader import Bag
    from vib_twin.calibration.groups import parse_groups
    from vib_twin.calibration.model_runs import model_runs
    from vib_twin.calibration.time_fit import TimeFit
    from vib_twin.calibration.validate import read_held_out, validate, validation_text
    from vib_twin.errors import ConfigError
    from vib_twin.output_path import check_file
    from vib_twin.sweep import check_backend

    groups = parse_groups(params, system.schema.specs, values)
    if bootstrap < 0:
        raise ConfigError(f"--bootstrap {bootstrap}: give a number of replicates >= 0")
    check_backend(backend, jobs, scheduler)  # before the bags are read
    if out is not None:
        check_file(out, "--out")
    check_report(report, validate_bags)
    module, name = RECORD_READERS[system.name.value]
    read: Callable[..., Any] = getattr(importlib.import_module(module), name)
    records = []
    for path in bags:
        with Bag(path) as bag:
            recorded = (bag.config or {}).get("system")
            if recorded is not None and recorded != system.name.value:
                raise BagError(
                    f"--bag {path}: recorded by {recorded}, not {system.name.value}; "
                    f"calibrate {recorded} from it, or give a bag of {system.name.value}"
                )
            records.append(read(bag, values))
    held = read_held_out(system.name.value, values, validate_bags, read)
    with model_runs(records, backend, jobs, scheduler) as runs:
        fit = TimeFit(dict(values), groups, records, runs)
        doc = {"system": system.name.value, "bags": [str(b) for b in bags]} | fit.run(bootstrap)
    text = time_text_of(doc)
    if held:
        calibration = doc["fit"]["nrmse"]
        doc["validation"] = validate(held, values, fit.fitted_values, system.modes, calibration)
        text += "\n" + validation_text(doc["validation"])
        _write_report(report, held, values, fit.fitted_values, doc, system.name.value)
    if out is not None:
        _write_out(system, out, ", ".join(str(b) for b in bags), params, fit.fitted_values)
    return doc, text


def _shown(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.5g}" for v in value) + "]"
    return f"{value:.5g}"


def text_of(doc: Mapping[str, Any]) -> str:
    lines = [f"{doc['system']}: modal updating (least squares on ln factors, 95 % intervals)"]
    for p in doc["parameters"]:
        lo, hi = p["factor_ci95"]
        lines.append(
            f"  {p['name']}: {_shown(p['initial'])} -> {_shown(p['value'])}  "
            f"factor {p['factor']:.4f} [{lo:.4f}, {hi:.4f}]  "
            f"({_shown(p['ci95'][0])} to {_shown(p['ci95'][1])})"
        )
    fit = doc["fit"]
    lines.append(f"  modes ({fit['frequency']}; sigma {fit['sigma']}):")
    for row in fit["modes"]:
        lines.append(
            f"    {row['dominant'] or '-':10s} measured {row['measured_hz']:8.3f} Hz  "
            f"before {row['initial_hz']:8.3f}  after {row['model_hz']:8.3f}  "
            f"error {row['error_percent']:+.3f} %"
        )
    lines.append(
        f"  chi^2 {fit['chi2']:.3g} on {fit['dof']} dof; condition number "
        f"{doc['condition_number']:.3g} (relative sensitivities)"
    )
    return "\n".join(lines)


def time_text_of(doc: Mapping[str, Any]) -> str:
    fit = doc["fit"]
    lines = [
        f"{doc['system']}: fit to {fit['records']} measured record(s), {fit['samples']} "
        f"samples (least squares on ln factors; 95 % intervals from the sensitivities"
        + (", and a block bootstrap)" if "bootstrap" in fit else ")")
    ]
    boot = {p["name"]: p for p in fit.get("bootstrap", {}).get("parameters", [])}
    for p in doc["parameters"]:
        lo, hi = p["factor_ci95"]
        line = (
            f"  {p['name']}: {_shown(p['initial'])} -> {_shown(p['value'])}  "
            f"factor {p['factor']:.4f} [{lo:.4f}, {hi:.4f}]"
        )
        if p["name"] in boot:
            blo, bhi = boot[p["name"]]["factor_ci95"]
            line += f"  bootstrap [{blo:.4f}, {bhi:.4f}]"
        lines.append(line)
    lines.append("  normalised r.m.s. error per output (before -> after):")
    for name, after in fit["nrmse"].items():
        lines.append(f"    {name:40s} {fit['nrmse_initial'][name]:.4f} -> {after:.4f}")
    lines.append(
        f"  condition number {doc['condition_number']:.3g} (relative sensitivities); "
        f"{fit['model_runs']} model runs"
    )
    return "\n".join(lines)
