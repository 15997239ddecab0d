"""One benchmark figure: ours, the baseline measured beside it, the target and the verdict."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any


class Check(StrEnum):
    """What the target is compared with, and how."""

    RATIO_AT_LEAST = "ratio>="  # ours / baseline >= target
    VALUE_AT_LEAST = "value>="  # a rate: value >= target
    VALUE_BELOW = "value<"  # a budget: value < target


@dataclass(frozen=True)
class Figure:
    name: str
    value: float
    unit: str
    baseline: float | None
    ratio: float | None
    target: float
    met: bool
    check: str
    baseline_label: str
    note: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def is_met(check: Check, value: float, ratio: float | None, target: float) -> bool:
    """The verdict, computed (never stated): a NaN or missing ratio is not met."""
    if check is Check.RATIO_AT_LEAST:
        return ratio is not None and math.isfinite(ratio) and ratio >= target
    if not math.isfinite(value):
        return False
    if check is Check.VALUE_AT_LEAST:
        return value >= target
    return value < target


def figure(
    name: str,
    value: float,
    unit: str,
    target: float,
    check: Check,
    *,
    baseline: float | None = None,
    baseline_label: str = "",
    note: str = "",
) -> Figure:
    """A figure; ``ratio`` is value / baseline whenever a baseline was measured."""
    ratio = None
    if baseline is not None:
        ratio = value / baseline if baseline != 0.0 else math.nan
    return Figure(
        name=name,
        value=float(value),
        unit=unit,
        baseline=None if baseline is None else float(baseline),
        ratio=ratio,
        target=float(target),
        met=is_met(check, float(value), ratio, float(target)),
        check=check.value,
        baseline_label=baseline_label,
        note=note,
    )


def failed(name: str, unit: str, target: float, check: Check, error: str) -> Figure:
    """A figure whose measurement failed: NaN, not met, the error in the note."""
    return figure(
        name,
        math.nan,
        unit,
        target,
        check,
        baseline=math.nan if check is Check.RATIO_AT_LEAST else None,
        note=f"FAILED: {error}",
    )
