"""``vib-twin calibrate SYSTEM --modes FILE --param P ...``: the fit, its words, its --out file."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
) -> tuple[dict[str, Any], str]:
    """The fit's document and its text; ``out`` (checked before the fit) gets the params
    file of every parameter, the fitted ones merged in."""
    from vib_twin.calibration.groups import parse_groups
    from vib_twin.calibration.measured_modes import read_modes
    from vib_twin.calibration.modal_fit import ModalData, ModalFit
    from vib_twin.calibration.params_out import params_document, write_params
    from vib_twin.output_path import check_file

    groups = parse_groups(params, system.schema.specs, values)
    data = ModalData(tuple(read_modes(modes_file)))
    if out is not None:
        check_file(out, "--out")
    fit = ModalFit(system.modes, values, groups, data, modes_file)
    doc = {"system": system.name.value} | fit.run()
    if out is not None:
        header = (
            f"# {system.node_name} parameters calibrated by vib-twin calibrate from "
            f"{modes_file} ({', '.join(params)}); every other parameter as it was set\n"
        )
        write_params(
            out,
            header,
            params_document(system.node_name, system.companion_nodes, fit.fitted_values),
        )
    return doc, text_of(doc)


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
