"""Machine-code kernels for the per-step loops that numpy cannot vectorise.

A nonlinear or time-varying model must be stepped sample after sample; in Python each step
costs tens of microseconds of interpreter overhead for a few hundred flops. ``kernel`` compiles
such a loop with numba (nopython mode, no fast-math, so results are IEEE-exact and do not
depend on how many steps one call makes: the live node stepping one sample per call and the
offline run stepping all of them in one call compute the same bits). Compiled code is cached
on disk (``__pycache__`` beside the module, or ``NUMBA_CACHE_DIR``), so only the first process
after an install pays the compile time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

Function = TypeVar("Function", bound=Callable[..., Any])


def kernel(function: Function) -> Function:
    """Compile ``function`` (numbers and numpy arrays in, no Python objects) to machine code."""
    return cast(Function, numba.njit(cache=True, nogil=True, fastmath=False)(function))
