"""``calibrate --validate BAG ...``: the twin before and after calibration against held-out
records: the normalised r.m.s. error of every measured output, the frequency of every mode
identified in the record against the model's, and pass/fail.

* NRMSE of a channel: r.m.s.(predicted - measured) / r.m.s.(measured - its mean) (1 for a
  prediction of the mean alone; a perfect model leaves the sensor noise).
* Noise floor of a channel: what a perfect model's NRMSE is, sigma / r.m.s.(measured - mean)
  with sigma the sensor noise the bag states (its /vib_twin/config: ``position_noise`` of
  joint positions, ``imu.*_variance`` of IMU fields, where ``noise_seed`` >= 0 added them; 0
  where it added none); a bag that states none (a field bag) takes the calibration's own NRMSE
  of the channel when it was fitted from bags, else 0 (said in ``floor_source``).
* A channel passes when what it leaves beyond the noise is small: NRMSE^2 <= floor^2 (1 + 3
  sqrt(2 / N)) + :data:`NRMSE_ALLOWANCE`^2, N its samples. The noise's mean square over N
  samples scatters by sqrt(2 / N) of itself, so a perfect model fails 0.1 % of the time; the
  allowance, 1 % of the signal's r.m.s. in quadrature, is what a noise-free record may leave
  (integration, the parameters' own scatter). Measured: the cab's 3 s held-out bag (N 3000)
  leaves 1.11 x the floor at the default seat stiffness (8 % off) and fails, 0.99 x
  calibrated; an absolute margin of 0.05 would have passed both.
* Modes: covariance SSI (output-only, :mod:`vib_twin.analysis.identification`) on the record's
  measured channels, in a band around the model's oscillatory modes the record resolves (at
  least :data:`RESOLVED_PERIODS` periods in it, below 0.4 of its rate); each identified mode
  paired with the nearest model mode by |s| / 2 pi. A mode passes when |error| <= the larger of
  :data:`FREQUENCY_TOLERANCE` (the issue's 0.5 %) and its identification's 95 % interval.
  A record too short to identify from is said (``modes_note``) and judged on its NRMSE alone.
* A bag passes when every channel and every identified mode does; ``pass`` is every bag's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vib_twin.calibration.measured_modes import pole_hz
from vib_twin.calibration.records import RecordModel
from vib_twin.config import ParameterValue
from vib_twin.models.modes import Mode, ModeKind

NRMSE_ALLOWANCE = 0.01
NOISE_SIGMAS = 3.0
FREQUENCY_TOLERANCE = 0.005
RESOLVED_PERIODS = 10
Z95 = 1.959963984540054
NYQUIST_SHARE = 0.4

ModesOf = Callable[[Mapping[str, ParameterValue]], list[Mode]]

CRITERION = (
    f"per channel NRMSE^2 <= floor^2 (1 + {NOISE_SIGMAS:g} sqrt(2 / samples)) + "
    f"{NRMSE_ALLOWANCE:g}^2; per identified mode |frequency error| <= "
    f"max({100 * FREQUENCY_TOLERANCE:g} %, its 95 % interval)"
)


@dataclass(frozen=True)
class HeldOut:
    """One held-out record: its name (the bag), the record, the parameters it states (its
    /vib_twin/config's, empty for a field bag) and its sample times (s) when the record has
    them (for the identification)."""

    name: str
    record: RecordModel
    stated: Mapping[str, ParameterValue]
    time: np.ndarray | None = None


def read_held_out(
    system: str,
    values: Mapping[str, ParameterValue],
    bags: Sequence[Path],
    read: Callable[..., RecordModel],
) -> list[HeldOut]:
    """The held-out records of ``--validate``, read as ``--bag`` reads its bags (``read``,
    the twin's reader of :data:`vib_twin.calibration.command.RECORD_READERS`), before any
    fit: a bag refused here costs no fit and writes nothing."""
    from vib_twin.bag.errors import BagError
    from vib_twin.bag.reader import Bag

    held = []
    for path in bags:
        with Bag(path) as bag:
            config = bag.config or {}
            recorded = config.get("system")
            if recorded is not None and recorded != system:
                raise BagError(
                    f"--validate {path}: recorded by {recorded}, not {system}; validate "
                    f"{system} against a bag of {system}"
                )
            record = read(bag, values)
            stated = config.get("parameters")
        held.append(
            HeldOut(
                str(path),
                record,
                dict(stated) if isinstance(stated, Mapping) else {},
                sample_times(record),
            )
        )
    return held


def sample_times(record: RecordModel) -> np.ndarray | None:
    """The record's sample times (s) where it keeps them (``time``, or a step ``dt``)."""
    time = getattr(record, "time", None)
    if isinstance(time, np.ndarray):
        return time
    dt = getattr(record, "dt", None)
    if isinstance(dt, float):
        return np.arange(record.measured.shape[0], dtype=np.float64) * dt
    return None


def nrmse(predicted: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Per channel (columns): r.m.s.(predicted - measured) / r.m.s.(measured - mean)."""
    spread = np.sqrt(np.mean((measured - measured.mean(axis=0)) ** 2, axis=0))
    error = np.sqrt(np.mean((predicted - measured) ** 2, axis=0))
    return np.asarray(error / np.where(spread > 0.0, spread, np.inf))


def stated_sigma(channel: str, stated: Mapping[str, ParameterValue]) -> float | None:
    """The sensor noise std the bag's parameters state for a "TOPIC FIELD" channel: 0 when
    noise_seed says none was added, None when the bag states nothing of it."""
    if not stated:
        return None
    seed = stated.get("noise_seed", -1)
    if not isinstance(seed, int | float) or seed < 0:
        return 0.0
    field = channel.rsplit(" ", 1)[-1].split(".", 1)[0]
    key = {
        "position": "position_noise",
        "linear_acceleration": "imu.linear_acceleration_variance",
        "angular_velocity": "imu.angular_velocity_variance",
    }.get(field)
    raw = None if key is None else stated.get(key)
    if not isinstance(raw, int | float):
        return None
    return float(raw) if field == "position" else math.sqrt(float(raw))


def validate(
    held_out: Sequence[HeldOut],
    before: Mapping[str, ParameterValue],
    after: Mapping[str, ParameterValue],
    modes_of: ModesOf,
    calibration_nrmse: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """The ``validation`` document of the twin at ``before`` and ``after`` on ``held_out``."""
    model_before, model_after = _oscillatory(modes_of(before)), _oscillatory(modes_of(after))
    bags = []
    for item in held_out:
        bags.append(_one(item, before, after, model_before, model_after, calibration_nrmse or {}))
    return {
        "criterion": CRITERION,
        "bags": bags,
        "pass_before": all(b["pass_before"] for b in bags),
        "pass": all(b["pass"] for b in bags),
    }


def _one(
    item: HeldOut,
    before: Mapping[str, ParameterValue],
    after: Mapping[str, ParameterValue],
    model_before: list[float],
    model_after: list[float],
    calibration_nrmse: Mapping[str, float],
) -> dict[str, Any]:
    measured = np.asarray(item.record.measured, dtype=np.float64)
    e_before = nrmse(item.record.predict(before), measured)
    e_after = nrmse(item.record.predict(after), measured)
    spread = np.sqrt(np.mean((measured - measured.mean(axis=0)) ** 2, axis=0))
    channels: dict[str, dict[str, Any]] = {}
    spread_of_power = math.sqrt(2.0 / measured.shape[0])
    for j, name in enumerate(item.record.channels):
        floor, source = _floor(name, item.stated, float(spread[j]), calibration_nrmse)
        limit = math.sqrt(floor**2 * (1 + NOISE_SIGMAS * spread_of_power) + NRMSE_ALLOWANCE**2)
        channels[name] = {
            "nrmse_before": float(e_before[j]),
            "nrmse_after": float(e_after[j]),
            "noise_floor": floor,
            "floor_source": source,
            "limit": limit,
            "pass_before": bool(e_before[j] <= limit),
            "pass": bool(e_after[j] <= limit),
        }
    doc: dict[str, Any] = {"bag": item.name, "channels": channels}
    modes, note = _mode_errors(item, measured, model_before, model_after)
    doc["modes"] = modes
    if note:
        doc["modes_note"] = note
    for suffix in ("_before", ""):
        doc["pass" + suffix] = all(c["pass" + suffix] for c in channels.values()) and all(
            m["pass" + suffix] for m in modes
        )
    return doc


def _floor(
    channel: str,
    stated: Mapping[str, ParameterValue],
    spread: float,
    calibration_nrmse: Mapping[str, float],
) -> tuple[float, str]:
    sigma = stated_sigma(channel, stated)
    if sigma is not None:
        floor = sigma / spread if spread > 0.0 else 0.0
        return floor, "stated sensor noise" if sigma > 0 else "no noise added (noise_seed -1)"
    if channel in calibration_nrmse:
        return float(calibration_nrmse[channel]), "the calibration's NRMSE of the channel"
    return 0.0, "not stated (a field bag): taken as 0"


def _oscillatory(modes: list[Mode]) -> list[float]:
    return sorted(
        pole_hz(m)
        for m in modes
        if m.kind is ModeKind.OSCILLATORY
        and m.damped_frequency_hz is not None
        and m.damping_ratio is not None
    )


def _mode_errors(
    item: HeldOut, measured: np.ndarray, model_before: list[float], model_after: list[float]
) -> tuple[list[dict[str, Any]], str | None]:
    from vib_twin.analysis.identification import (
        IdentificationError,
        decimate,
        decimation_factor,
        identify,
    )

    time = item.time
    if time is None or time.size < 3:
        return [], "the record has no sample times: modes not identified"
    fs = (time.size - 1) / float(time[-1] - time[0])
    duration = float(time[-1] - time[0])
    resolved = [f for f in model_after if RESOLVED_PERIODS / duration <= f <= NYQUIST_SHARE * fs]
    if not resolved:
        return [], (
            f"no model mode between {RESOLVED_PERIODS / duration:.3g} Hz ({RESOLVED_PERIODS} "
            f"periods in the {duration:.3g} s record) and {NYQUIST_SHARE * fs:.3g} Hz: modes "
            "not identified"
        )
    band = (0.7 * min(resolved), min(1.3 * max(resolved), 0.45 * fs))
    q = decimation_factor(fs, band[1])
    try:
        result = identify(decimate(measured, q), fs / q, band, list(item.record.channels))
    except IdentificationError as exc:
        return [], f"modes not identified: {exc}"
    rows = []
    for m in result.modes:
        f_before = min(model_before, key=lambda f: abs(f - m.frequency_hz))
        f_after = min(model_after, key=lambda f: abs(f - m.frequency_hz))
        sigma = m.frequency_std_hz if math.isfinite(m.frequency_std_hz) else 0.0
        tolerance = 100.0 * max(FREQUENCY_TOLERANCE, Z95 * sigma / m.frequency_hz)
        err_before = 100.0 * (f_before - m.frequency_hz) / m.frequency_hz
        err_after = 100.0 * (f_after - m.frequency_hz) / m.frequency_hz
        rows.append(
            {
                "identified_hz": m.frequency_hz,
                "frequency_std_hz": m.frequency_std_hz,
                "before_hz": f_before,
                "after_hz": f_after,
                "error_before_percent": err_before,
                "error_percent": err_after,
                "tolerance_percent": tolerance,
                "pass_before": bool(abs(err_before) <= tolerance),
                "pass": bool(abs(err_after) <= tolerance),
            }
        )
    note = None if rows else f"no stable mode identified in {band[0]:.4g}-{band[1]:.4g} Hz"
    return rows, note


def validation_text(doc: Mapping[str, Any]) -> str:
    """The ``validation`` document as lines of the text output."""
    lines = [f"  validation ({doc['criterion']}):"]
    for bag in doc["bags"]:
        verdict = "pass" if bag["pass"] else "FAIL"
        was = "pass" if bag["pass_before"] else "fail"
        lines.append(f"    {bag['bag']}: {verdict} (before calibration: {was})")
        for name, c in bag["channels"].items():
            lines.append(
                f"      {name:40s} NRMSE before {c['nrmse_before']:.4f}  after "
                f"{c['nrmse_after']:.4f}  floor {c['noise_floor']:.4f}  limit {c['limit']:.4f}"
                + ("" if c["pass"] else "  FAIL")
            )
        for m in bag["modes"]:
            lines.append(
                f"      mode {m['identified_hz']:10.3f} Hz identified: before "
                f"{m['error_before_percent']:+.3f} %, after {m['error_percent']:+.3f} % "
                f"(tolerance {m['tolerance_percent']:.3g} %)" + ("" if m["pass"] else "  FAIL")
            )
        if "modes_note" in bag:
            lines.append(f"      {bag['modes_note']}")
    lines.append(f"  validation: {'pass' if doc['pass'] else 'FAIL'}")
    return "\n".join(lines)
