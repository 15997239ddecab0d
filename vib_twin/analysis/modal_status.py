"""The modes of one window against a reference: deviations in Hz and in sigma, and a level.

The reference is a modes file as ``vib-twin identify --json`` writes it (or YAML of its
keys, or ``vib-twin modes --json``: read by the calibration's reader,
:func:`vib_twin.calibration.measured_modes.read_modes`). Its modes are paired with the
window's as ``calibrate`` pairs measured modes with the model's: by MAC (> 0.5) over the
channels both shapes have, the rest in ascending frequency order with gaps (least squared
log-ratio); each window mode taken once.

A deviation is the window's value minus the reference's, in Hz (damping: in ratio) and in
sigma, sigma = sqrt(sigma_ref^2 + sigma_window^2): the difference of two estimates, each
with its own scatter (a sigma not stated or not estimated counts 0, except the reference
frequency's, which is then :data:`DEFAULT_FREQUENCY_SIGMA` of it as ``calibrate`` takes it).
The damping ratio counts only where the reference states its sigma. Level: OK when every
|deviation| <= ``n_warn`` sigma, ERROR when one is > ``n_error`` sigma, WARN between, and
WARN for a reference mode the window did not identify. Defaults 2 and 3: outside the 95 %
interval the issue's intervals state is a warning (for honest sigmas about 1 window in 20
per quantity; the input-output bootstrap sigma is 2-3x conservative, the B7 study, so
far fewer), beyond 3 sigma (0.3 %) an error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vib_twin.analysis.identification import IdentifiedMode
from vib_twin.analysis.monitor import Level
from vib_twin.calibration.measured_modes import (
    DEFAULT_FREQUENCY_SIGMA,
    MeasuredMode,
    in_order,
    mac,
    read_modes,
)
from vib_twin.errors import ConfigError

DEFAULT_N_WARN = 2.0
DEFAULT_N_ERROR = 3.0
MIN_MAC = 0.5  # as calibrate's pairing by shape

Value = float | str


@dataclass(frozen=True)
class ModeStatus:
    """One mode's verdict: ``number`` counts the reference's modes from 1 (the window's
    without a reference); ``label`` its dominant DOF or its largest shape component."""

    number: int
    label: str
    level: Level
    message: str
    values: dict[str, Value]

    @property
    def name(self) -> str:
        return f"modal_tracker: mode {self.number} ({self.label})"


def read_reference(path: Path, what: str = "reference") -> list[MeasuredMode]:
    """The reference's modes; ConfigError naming ``what`` (the option or parameter) and why."""
    try:
        modes = read_modes(path)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("--modes", what, 1)) from None
    if not modes:
        raise ConfigError(f"{what} {path}: no oscillatory mode to track")
    return modes


def pair_reference(
    reference: Sequence[MeasuredMode], window: Sequence[IdentifiedMode]
) -> list[int | None]:
    """For each reference mode, the index of its window mode, or None."""
    pairs: list[int | None] = [None] * len(reference)
    free = list(range(len(window)))
    for k, ref in enumerate(reference):
        if ref.shape and free:
            best = max(free, key=lambda i: mac(ref.shape, window[i].shape))
            if mac(ref.shape, window[best].shape) > MIN_MAC:
                pairs[k] = best
                free.remove(best)
    rest = sorted((k for k in range(len(reference)) if pairs[k] is None),
                  key=lambda k: reference[k].frequency_hz)  # fmt: skip
    ordered = sorted(free, key=lambda i: window[i].frequency_hz)
    f_window = [window[i].frequency_hz for i in ordered]
    if len(rest) > len(ordered):  # more reference modes than found: the found onto them
        chosen = in_order(f_window, [reference[k].frequency_hz for k in rest])
        for i, j in zip(ordered, chosen, strict=True):
            if j is not None:
                pairs[rest[j]] = i
        return pairs
    for k, j in zip(rest, in_order([reference[k].frequency_hz for k in rest], f_window),
                    strict=True):  # fmt: skip
        pairs[k] = None if j is None else ordered[j]
    return pairs


def largest_component(shape: dict[str, float]) -> str:
    return max(shape, key=lambda n: abs(shape[n])) if shape else "no shape"


def _sigma(*parts: float | None) -> float:
    return math.sqrt(sum(p * p for p in parts if p is not None and math.isfinite(p)))


def _level(deviations: Sequence[float], n_warn: float, n_error: float) -> Level:
    worst = max((abs(d) for d in deviations if math.isfinite(d)), default=0.0)
    return Level.OK if worst <= n_warn else Level.WARN if worst <= n_error else Level.ERROR


def _mode_values(mode: IdentifiedMode) -> dict[str, Value]:
    return {
        "frequency_hz": mode.frequency_hz,
        "damping_ratio": mode.damping_ratio,
        "frequency_std_hz": mode.frequency_std_hz,
        "damping_std": mode.damping_std,
    }


def compare(
    ref: MeasuredMode, number: int, mode: IdentifiedMode | None, n_warn: float, n_error: float
) -> ModeStatus:
    """One reference mode against its window mode (None: not identified)."""
    label = ref.dominant or largest_component(ref.shape)
    values: dict[str, Value] = {"reference_frequency_hz": ref.frequency_hz}
    if ref.damping_ratio is not None:
        values["reference_damping_ratio"] = ref.damping_ratio
    if mode is None:
        return ModeStatus(number, label, Level.WARN, "not identified in this window", values)
    ref_sigma = ref.frequency_std_hz
    if ref_sigma is None:
        ref_sigma = DEFAULT_FREQUENCY_SIGMA * ref.frequency_hz
    df = mode.frequency_hz - ref.frequency_hz
    df_sigma = df / _sigma(ref_sigma, mode.frequency_std_hz)
    values |= _mode_values(mode) | {"deviation_hz": df, "deviation_sigma": df_sigma}
    deviations = [df_sigma]
    text = (
        f"{mode.frequency_hz:.4g} Hz, {100 * df / ref.frequency_hz:+.3g} % "
        f"({df_sigma:+.3g} sigma) from {ref.frequency_hz:.4g} Hz"
    )
    if ref.damping_ratio is not None:
        dz = mode.damping_ratio - ref.damping_ratio
        values["damping_deviation"] = dz
        if ref.damping_std is not None:
            dz_sigma = dz / _sigma(ref.damping_std, mode.damping_std)
            values["damping_deviation_sigma"] = dz_sigma
            deviations.append(dz_sigma)
            text += f"; zeta {mode.damping_ratio:.3g} ({dz_sigma:+.3g} sigma)"
    if ref.shape and mode.shape:
        values["mac"] = mac(ref.shape, mode.shape)
    return ModeStatus(number, label, _level(deviations, n_warn, n_error), text, values)


def mode_statuses(
    window: Sequence[IdentifiedMode],
    reference: Sequence[MeasuredMode] | None,
    n_warn: float = DEFAULT_N_WARN,
    n_error: float = DEFAULT_N_ERROR,
) -> list[ModeStatus]:
    """One status per reference mode (in the reference's order); without a reference, one
    OK status per window mode (in frequency order)."""
    if not 0 < n_warn <= n_error:
        raise ConfigError(
            f"n_warn = {n_warn:g}, n_error = {n_error:g}: valid 0 < n_warn <= n_error (sigma)"
        )
    if reference is None:
        return [
            ModeStatus(
                k,
                largest_component(m.shape),
                Level.OK,
                f"{m.frequency_hz:.4g} Hz, zeta {m.damping_ratio:.3g}",
                _mode_values(m),
            )
            for k, m in enumerate(window, start=1)
        ]
    pairs = pair_reference(reference, window)
    return [
        compare(ref, k, None if j is None else window[j], n_warn, n_error)
        for k, (ref, j) in enumerate(zip(reference, pairs, strict=True), start=1)
    ]
