"""One benchmark figure: ours, the baseline measured beside it, the target and the verdict."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any


class Check(StrEnum):
    """What the target is compared with, and how.

    A baseline beside a ``value`` check (a reference loop's speed) is there for the reader:
    its ratio is computed, the verdict is on the value.
    """

    RATIO_AT_LEAST = "ratio>="  # ours / baseline >= target
    RATIO_AT_MOST = "ratio<="  # ours / baseline <= target (a long record's memory / a short's)
    VALUE_AT_LEAST = "value>="  # a rate: value >= target
    VALUE_BELOW = "value<"  # a budget: value < target
    VALUE_BETWEEN = "value in"  # a share: target <= value <= upper (an interval's coverage)
    # a live timing figure (late share, period jitter) against the machine's floor measured
    # beside it: value <= 2 x baseline + target (target in the value's unit)
    WITHIN_TWICE_FLOOR = "value<=2*baseline+"


# judged on the baseline
BASELINE_CHECKS = (Check.RATIO_AT_LEAST, Check.RATIO_AT_MOST, Check.WITHIN_TWICE_FLOOR)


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
    upper: float | None = None  # VALUE_BETWEEN's upper end (target the lower)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def is_met(
    check: Check,
    value: float,
    ratio: float | None,
    target: float,
    baseline: float | None = None,
    upper: float | None = None,
) -> bool:
    """The verdict, computed (never stated): a NaN or missing ratio or floor is not met."""
    if check is Check.RATIO_AT_LEAST:
        return ratio is not None and math.isfinite(ratio) and ratio >= target
    if check is Check.RATIO_AT_MOST:
        return ratio is not None and math.isfinite(ratio) and ratio <= target
    if not math.isfinite(value):
        return False
    if check is Check.WITHIN_TWICE_FLOOR:
        return baseline is not None and math.isfinite(baseline) and value <= 2 * baseline + target
    if check is Check.VALUE_AT_LEAST:
        return value >= target
    if check is Check.VALUE_BETWEEN:
        return upper is not None and target <= value <= upper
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
    upper: float | None = None,
) -> Figure:
    """A figure; ``ratio`` is value / baseline whenever a baseline was measured (NaN, null
    in the JSON, when the baseline is 0: a floor that was never late)."""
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
        met=is_met(
            check,
            float(value),
            ratio,
            float(target),
            None if baseline is None else float(baseline),
            None if upper is None else float(upper),
        ),
        check=check.value,
        baseline_label=baseline_label,
        note=note,
        upper=None if upper is None else float(upper),
    )


def failed(
    name: str, unit: str, target: float, check: Check, error: str, upper: float | None = None
) -> Figure:
    """A figure whose measurement failed: NaN, not met, the error in the note."""
    return figure(
        name,
        math.nan,
        unit,
        target,
        check,
        baseline=math.nan if check in BASELINE_CHECKS else None,
        note=f"FAILED: {error}",
        upper=upper,
    )
