"""Measured modes (``identify --json`` or YAML of its keys) and their pairing with the model's."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vib_twin.config import read_yaml
from vib_twin.errors import ConfigError
from vib_twin.models.modes import Mode

# Without a stated frequency_std_hz a mode's frequency is taken as known to 1 % (1 sigma): an
# impact test's peak-picking at the 0.1-0.25 Hz resolution of a few seconds' record near 20 Hz.
DEFAULT_FREQUENCY_SIGMA = 0.01


@dataclass(frozen=True)
class MeasuredMode:
    frequency_hz: float
    frequency_std_hz: float | None = None
    damping_ratio: float | None = None
    damping_std: float | None = None
    dominant: str | None = None
    shape: dict[str, float] = field(default_factory=dict)

    @property
    def sigma_hz(self) -> float:
        if self.frequency_std_hz is not None:
            return self.frequency_std_hz
        return DEFAULT_FREQUENCY_SIGMA * self.frequency_hz


def read_modes(path: Path) -> list[MeasuredMode]:
    """The ``modes`` list of ``path`` (JSON is YAML); ConfigError naming the file and entry."""
    try:
        doc = read_yaml(path)
    except ConfigError as exc:
        raise ConfigError(f"--modes {exc}") from None
    entries = doc.get("modes") if isinstance(doc, Mapping) else None
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"--modes {path}: expected a non-empty list under 'modes'")
    return [
        _mode(path, i, _pole_entry(e))
        for i, e in enumerate(entries, start=1)
        if not isinstance(e, Mapping) or e.get("kind", "oscillatory") == "oscillatory"
    ]


def _pole_entry(entry: Any) -> Any:
    """An entry of ``vib-twin modes --json`` (the model's own modes: it has
    ``damped_frequency_hz``) with frequency_hz its pole's |s| / 2 pi, the quantity compared;
    its real eigenvalues are left out above."""
    if not isinstance(entry, Mapping) or "damped_frequency_hz" not in entry:
        return entry
    damped, zeta = entry.get("damped_frequency_hz"), entry.get("damping_ratio")
    if isinstance(damped, int | float) and isinstance(zeta, int | float) and abs(zeta) < 1:
        return dict(entry) | {"frequency_hz": damped / math.sqrt(1.0 - zeta**2)}
    return entry


def _number(path: Path, i: int, entry: Mapping[str, Any], key: str, low: float) -> float | None:
    raw = entry.get(key)
    if raw is None:
        return None
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
        raise ConfigError(f"--modes {path}: mode {i}: {key} = {raw!r} is not a finite number")
    if raw <= low:
        raise ConfigError(f"--modes {path}: mode {i}: {key} = {raw!r} must be > {low:g}")
    return float(raw)


def _mode(path: Path, i: int, entry: Any) -> MeasuredMode:
    if not isinstance(entry, Mapping):
        raise ConfigError(f"--modes {path}: mode {i} is not a mapping of frequency_hz, ...")
    frequency = _number(path, i, entry, "frequency_hz", 0.0)
    if frequency is None:
        raise ConfigError(f"--modes {path}: mode {i} has no frequency_hz")
    dominant = entry.get("dominant")
    if dominant is not None and not isinstance(dominant, str):
        raise ConfigError(f"--modes {path}: mode {i}: dominant must be a DOF name")
    shape = entry.get("shape") or {}
    if not isinstance(shape, Mapping) or not all(
        isinstance(v, int | float) and math.isfinite(v) for v in shape.values()
    ):
        raise ConfigError(f"--modes {path}: mode {i}: shape must map names to finite numbers")
    return MeasuredMode(
        frequency,
        _number(path, i, entry, "frequency_std_hz", 0.0),
        _number(path, i, entry, "damping_ratio", -1.0),
        _number(path, i, entry, "damping_std", 0.0),
        dominant,
        {str(k): float(v) for k, v in shape.items()},
    )


def pole_hz(mode: Mode) -> float:
    """|s| / 2 pi of the mode's pole, what a measured peak or an identified pole estimates:
    Im s = |s| sqrt(1 - zeta^2)."""
    assert mode.damped_frequency_hz is not None and mode.damping_ratio is not None
    return mode.damped_frequency_hz / math.sqrt(1.0 - mode.damping_ratio**2)


def mac(a: Mapping[str, float], b: Mapping[str, float]) -> float:
    """Modal assurance criterion over the names both shapes have (0 if none)."""
    names = sorted(set(a) & set(b))
    if not names:
        return 0.0
    x, y = np.array([a[n] for n in names]), np.array([b[n] for n in names])
    denominator = float(x @ x) * float(y @ y)
    return 0.0 if denominator == 0.0 else float(x @ y) ** 2 / denominator


def pair_modes(measured: Sequence[MeasuredMode], model: Sequence[Mode]) -> list[int | None]:
    """For each measured mode, the index of its oscillatory model mode: by ``dominant`` DOF
    first, then by MAC (> 0.5) over the shape names the model's DOFs share, the rest in
    ascending frequency order (:func:`in_order`); each model mode taken once; None if none
    is left."""
    oscillatory = [i for i, m in enumerate(model) if m.oscillatory]
    pairs: list[int | None] = [None] * len(measured)
    free = list(oscillatory)
    for k, mode in enumerate(measured):
        if mode.dominant is not None:
            pairs[k] = next((i for i in free if model[i].dominant == mode.dominant), None)
            if pairs[k] is not None:
                free.remove(pairs[k])  # type: ignore[arg-type]
    for k, mode in enumerate(measured):
        if mode.dominant is None and mode.shape and free:
            best = max(free, key=lambda i: mac(mode.shape, model[i].shape))
            if mac(mode.shape, model[best].shape) > 0.5:
                pairs[k] = best
                free.remove(best)
    rest = sorted(
        (k for k, m in enumerate(measured) if m.dominant is None and pairs[k] is None),
        key=lambda k: measured[k].frequency_hz,
    )
    ordered = sorted(free, key=lambda i: pole_hz(model[i]))
    chosen = in_order(
        [measured[k].frequency_hz for k in rest], [pole_hz(model[i]) for i in ordered]
    )
    for k, j in zip(rest, chosen, strict=True):
        pairs[k] = None if j is None else ordered[j]
    return pairs


# A measured mode paired by frequency alone lies within this factor of its model mode: one
# further off (a stiffness four times the start's) is not the same mode, or no fit from here.
PAIRING_RATIO = 2.0


def in_order(measured: Sequence[float], model: Sequence[float]) -> list[int | None]:
    """Ascending measured frequencies onto ascending model ones in the same order, gaps
    allowed (a band that missed a mode): the assignment of least sum of (ln f / f_model)^2,
    by dynamic programming; None for all if there are more measured than model modes, and
    None for a mode more than :data:`PAIRING_RATIO` from the one it would take."""
    m, n = len(measured), len(model)
    if m > n:
        return [None] * m
    cost = np.full((m + 1, n + 1), np.inf)
    cost[0, :] = 0.0
    for a in range(1, m + 1):
        for b in range(a, n + 1):
            take = cost[a - 1, b - 1] + math.log(measured[a - 1] / model[b - 1]) ** 2
            cost[a, b] = min(cost[a, b - 1], take)
    chosen: list[int | None] = [None] * m
    a, b = m, n
    while a > 0:
        if b > a and cost[a, b] == cost[a, b - 1]:
            b -= 1
        else:
            chosen[a - 1] = b - 1
            a, b = a - 1, b - 1
    far = math.log(PAIRING_RATIO)
    return [
        None if j is None or abs(math.log(f / model[j])) > far else j
        for f, j in zip(measured, chosen, strict=True)
    ]


def check_paired(path: Path, measured: Sequence[MeasuredMode], model: Sequence[Mode]) -> None:
    """ConfigError naming the first measured mode no model mode pairs with."""
    for k, index in enumerate(pair_modes(measured, model), start=1):
        if index is None:
            mode = measured[k - 1]
            how = f"dominant {mode.dominant}" if mode.dominant else f"{mode.frequency_hz:g} Hz"
            have = ", ".join(f"{m.dominant} {pole_hz(m):.2f} Hz" for m in model if m.oscillatory)
            raise ConfigError(
                f"--modes {path}: mode {k} ({how}) pairs with no mode of the model "
                f"(its oscillatory modes: {have})"
            )
