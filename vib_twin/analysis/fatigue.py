"""Durability: rainflow cycle counting (ASTM E1049-85 §5.4.4) and damage-equivalent loads.

Used on actuator and constraint forces and on seal motion of the joint rig: what the rig's
structure and the seals must survive, as cycles of range and mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vib_twin.analysis.errors import AnalysisError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Cycles:
    """Counted cycles: range (peak to valley), mean and count (1.0 full, 0.5 half)."""

    range: FloatArray
    mean: FloatArray
    count: FloatArray

    @property
    def total(self) -> float:
        return float(self.count.sum())


def turning_points(signal: ArrayLike) -> FloatArray:
    """Peaks and valleys of a history, plateaus collapsed, ends kept (ASTM E1049 §3)."""
    x: FloatArray = np.asarray(signal, dtype=np.float64)
    if x.ndim != 1:
        raise AnalysisError(f"signal must be 1-D, got shape {x.shape}")
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise AnalysisError("signal must be non-empty and finite (NaN/inf found or no samples)")
    x = x[np.concatenate([[True], np.diff(x) != 0])]  # drop repeated values
    if x.size >= 3:
        slope = np.sign(np.diff(x))
        x = x[np.concatenate([[True], slope[1:] != slope[:-1], [True]])]
    return x


def rainflow(signal: ArrayLike) -> Cycles:
    """Rainflow counting per ASTM E1049-85 §5.4.4 (three-point rule, residue as halves)."""
    points = turning_points(signal)
    ranges: list[float] = []
    means: list[float] = []
    counts: list[float] = []
    stack: list[float] = []
    for p in points:
        stack.append(float(p))
        while len(stack) >= 3:
            x_range = abs(stack[-1] - stack[-2])
            y_range = abs(stack[-2] - stack[-3])
            if x_range < y_range:
                break
            ranges.append(y_range)
            means.append((stack[-2] + stack[-3]) / 2)
            if len(stack) == 3:
                # Y contains the starting point: count it as a half cycle, drop that point
                counts.append(0.5)
                stack.pop(0)
            else:
                counts.append(1.0)
                stack[-3:] = stack[-1:]  # Y's two points go
    for a, b in zip(stack[:-1], stack[1:], strict=False):
        ranges.append(abs(b - a))
        means.append((a + b) / 2)
        counts.append(0.5)
    return Cycles(np.array(ranges), np.array(means), np.array(counts))


def damage_equivalent_load(
    cycles: Cycles, basquin_exponent: float, equivalent_cycles: float
) -> float:
    """Range of ``equivalent_cycles`` constant-amplitude cycles doing the same Palmgren-Miner
    damage as ``cycles`` under an S-N curve N S^m = const (Basquin exponent m)."""
    m = float(basquin_exponent)
    if not math.isfinite(m) or m <= 0:
        raise AnalysisError(
            f"basquin_exponent = {basquin_exponent!r}; it must be > 0 (steel ~3-5, composites ~10)"
        )
    n = float(equivalent_cycles)
    if not math.isfinite(n) or n <= 0:
        raise AnalysisError(f"equivalent_cycles = {equivalent_cycles!r}; it must be > 0")
    damage = float(np.sum(cycles.count * cycles.range**m))
    return float((damage / n) ** (1.0 / m))


def range_histogram(cycles: Cycles, bins: int = 20) -> tuple[FloatArray, FloatArray]:
    """Cycle counts per range bin: (bin edges, counts)."""
    if bins < 1:
        raise AnalysisError(f"bins = {bins!r}; it must be >= 1")
    top = float(cycles.range.max()) if cycles.range.size else 1.0
    counts, edges = np.histogram(
        cycles.range, bins=bins, range=(0.0, top or 1.0), weights=cycles.count
    )
    return edges.astype(float), counts.astype(float)
