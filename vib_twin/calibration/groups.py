"""Parameter groups of ``--param``: a schema key, or some elements of a vector key, scaled by
one factor together."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from vib_twin.config import ParameterKind, ParameterSpec, ParameterValue
from vib_twin.errors import ConfigError

_SYNTAX = re.compile(r"^([A-Za-z_][\w.]*)(?:\[([\d,\s]+)\])?$")


@dataclass(frozen=True)
class ParameterGroup:
    """``text`` as given; ``key`` the schema key; ``elements`` the vector's indices (None: a
    scalar); ``initial`` the values the factor multiplies; ``bounds`` of the factor."""

    text: str
    key: str
    elements: tuple[int, ...] | None
    initial: tuple[float, ...]
    factor_bounds: tuple[float, float]

    def scaled(self, values: Mapping[str, ParameterValue], factor: float) -> ParameterValue:
        """The key's value with the group's elements set to factor x initial."""
        if self.elements is None:
            return factor * self.initial[0]
        current = values[self.key]
        vector = [float(v) for v in current] if isinstance(current, list) else []
        for i, v0 in zip(self.elements, self.initial, strict=True):
            vector[i] = factor * v0
        return vector

    def shown(self, factor: float) -> float | list[float]:
        """The group's values at ``factor``: a number for a scalar, a list for elements."""
        if self.elements is None:
            return factor * self.initial[0]
        return [factor * v for v in self.initial]


def parse_groups(
    texts: Sequence[str], specs: Mapping[str, ParameterSpec], values: Mapping[str, ParameterValue]
) -> list[ParameterGroup]:
    """The ``--param`` texts as groups; ConfigError naming the text for an unknown key, an
    index out of range, a group overlapping another, a zero start (no factor moves it)."""
    groups: list[ParameterGroup] = []
    taken: dict[tuple[str, int], str] = {}
    for text in texts:
        group = _group(text, specs, values)
        for element in group.elements or (0,):
            other = taken.get((group.key, element))
            if other is not None:
                raise ConfigError(
                    f"--param {text!r} overlaps --param {other!r} (each element in one group)"
                )
            taken[(group.key, element)] = text
        groups.append(group)
    return groups


def _group(
    text: str, specs: Mapping[str, ParameterSpec], values: Mapping[str, ParameterValue]
) -> ParameterGroup:
    match = _SYNTAX.match(text.strip())
    if match is None:
        raise ConfigError(
            f"--param {text!r}: expected NAME or 'NAME[i,j,...]' (0-based elements of a vector)"
        )
    key, index_text = match.group(1), match.group(2)
    spec = specs.get(key)
    numeric = (ParameterKind.FLOAT, ParameterKind.FLOAT_ARRAY)
    if spec is None or spec.kind not in numeric:
        fitted = sorted(k for k, s in specs.items() if s.kind in numeric)
        what = "is not a parameter" if spec is None else "is not a real number"
        raise ConfigError(
            f"--param {text!r}: {key} {what} of the schema; valid: {', '.join(fitted)}"
        )
    value = values[key]
    if spec.kind is ParameterKind.FLOAT:
        if index_text is not None:
            raise ConfigError(f"--param {text!r}: {key} is a scalar; give it without [...]")
        elements: tuple[int, ...] | None = None
        initial: tuple[float, ...] = (float(value),)  # type: ignore[arg-type]
    else:
        vector = [float(v) for v in value] if isinstance(value, list) else []
        elements = (
            tuple(range(len(vector)))
            if index_text is None
            else tuple(int(i) for i in index_text.split(",") if i.strip())
        )
        if not elements or len(set(elements)) != len(elements):
            raise ConfigError(f"--param {text!r}: give distinct element indices")
        bad = [i for i in elements if i >= len(vector)]
        if bad:
            raise ConfigError(
                f"--param {text!r}: {key} has {len(vector)} elements (0 to {len(vector) - 1})"
            )
        initial = tuple(vector[i] for i in elements)
    if any(v <= 0.0 or not math.isfinite(v) for v in initial):
        raise ConfigError(
            f"--param {text!r}: {key} starts at {shown_values(initial)}; a factor fits a "
            f"positive start: give one with --set {key}=VALUE"
        )
    low = -math.inf if spec.minimum is None else spec.minimum
    high = math.inf if spec.maximum is None else spec.maximum
    if spec.exclusive_minimum:
        low = math.nextafter(low, math.inf)
    bounds = (max(low / v for v in initial), min(high / v for v in initial))
    return ParameterGroup(text, key, elements, initial, bounds)


def shown_values(values: Sequence[float]) -> str:
    return f"{values[0]:g}" if len(values) == 1 else "[" + ", ".join(f"{v:g}" for v in values) + "]"
