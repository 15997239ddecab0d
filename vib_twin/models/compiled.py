"""Machine-code kernels for the per-step loops that numpy cannot vectorise.

A nonlinear or time-varying model must be stepped sample after sample; in Python each step
costs tens of microseconds of interpreter overhead for a few hundred flops. ``kernel`` compiles
such a loop with numba (nopython mode, no fast-math, so results are IEEE-exact and do not
depend on how many steps one call makes: the live node stepping one sample per call and the
offline run stepping all of them in one call compute the same bits). Compiled code is cached
on disk (``__pycache__`` beside the module, or ``NUMBA_CACHE_DIR``), so only the first process
after an install pays the compile time (``scripts/warm_kernels.py`` pays it at set-up).

Loading numba and LLVM costs memory and start-up time that a process that only reads bags or
lists modes should not pay: a kernel is compiled (or loaded from the cache) on its first call.
At that moment every kernel of its module is made a numba function and put in place of its
stand-in in the module's namespace, so kernels calling each other find compiled functions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

Function = TypeVar("Function", bound=Callable[..., Any])


class _Kernel:
    """Stands in for a kernel until its module's first kernel call (see the module doc)."""

    def __init__(self, function: Callable[..., Any]) -> None:
        self.function = function
        self.compiled: Callable[..., Any] | None = None
        self.__name__ = function.__name__
        self.__doc__ = function.__doc__

    def __call__(self, *args: Any) -> Any:
        if self.compiled is None:
            _compile_namespace(self.function.__globals__)
        return cast(Callable[..., Any], self.compiled)(*args)


def _compile_namespace(namespace: dict[str, Any]) -> None:
    import numba  # only now: see the module docstring

    for name, value in list(namespace.items()):
        if isinstance(value, _Kernel):
            if value.compiled is None:
                value.compiled = numba.njit(cache=True, nogil=True, fastmath=False)(value.function)
            namespace[name] = value.compiled


def kernel(function: Function) -> Function:
    """Compile ``function`` (numbers and numpy arrays in, no Python objects) to machine code,
    at its module's first kernel call."""
    return cast(Function, _Kernel(function))
