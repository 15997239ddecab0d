"""Input checks shared by the excitation modules."""

from __future__ import annotations

import math

import numpy as np

from vib_twin.excitation.errors import ExcitationError


def as_real(value: object) -> float | None:
    """``value`` as a float if it is a real number, else None.

    bool is an int subclass, but True/False as a length or a time is a config mistake, not
    1/0, so it is refused."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return None
    return float(value)


def check_real(
    owner: str,
    name: str,
    value: object,
    unit: str,
    *,
    minimum: float | None = None,
    strict: bool = True,
    allow_inf: bool = False,
) -> float:
    """``value`` as a float; finite (or +inf with ``allow_inf``) and, with ``minimum``,
    above it (or at it, unless ``strict``)."""
    x = as_real(value)
    valid = "a number" if allow_inf else "a finite number"
    if minimum is not None:
        valid = f"{valid} {'>' if strict else '>='} {minimum:g} {unit}".rstrip()
    if x is None:
        raise ExcitationError(f"{owner}.{name} = {value!r} is invalid; it must be {valid}")
    finite = math.isfinite(x) or (allow_inf and x == math.inf)
    in_range = minimum is None or (x > minimum if strict else x >= minimum)
    if not (finite and in_range):
        raise ExcitationError(f"{owner}.{name} = {value!r} {unit} is invalid; it must be {valid}")
    return x
