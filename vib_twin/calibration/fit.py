"""The fit engine both calibrations share: factors on parameter groups fitted by bounded
least squares on their logarithms, x_j = ln(factor_j), to a standardised residual r(x).

Intervals are those of the factors' logarithms, cov(x) = s (J^T J)^-1 with J = dr/dx at the
optimum (central differences) and s a variance scale the caller chooses (1 for stated
sigmas, the reduced chi^2 for residuals whitened by a guess); factor_ci95 =
exp(x +- 1.96 sd(x)). The condition number is that of the relative sensitivities (columns per
ln factor, i.e. scaled by the parameters' values). A set the data cannot tell apart (a null
direction of those sensitivities at the start) is refused naming its groups.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.optimize

from vib_twin.calibration.groups import ParameterGroup
from vib_twin.config import ParameterValue
from vib_twin.errors import ConfigError

Z95 = 1.959963984540054
STEP = 1e-4  # central-difference step in ln(factor): truncation error ~ STEP^2 relative
RANK_TOLERANCE = 1e-6  # singular values of the relative sensitivities below this x the largest


class LnFactorFit(ABC):
    """Subclasses give :meth:`residual` (standardised) and may give
    :meth:`relative_sensitivity` (d ln y / d ln p; the Jacobian itself by default)."""

    measured_what = "measured values"  # how the refusal names the data
    more_what = "data"  # what to measure more of

    def __init__(self, values: dict[str, ParameterValue], groups: Sequence[ParameterGroup]) -> None:
        self.values, self.groups = dict(values), tuple(groups)
        self.fitted_values: dict[str, ParameterValue] = dict(values)

    def values_at(self, x: np.ndarray) -> dict[str, ParameterValue]:
        values = dict(self.values)
        for group, xj in zip(self.groups, x, strict=True):
            values[group.key] = group.scaled(values, math.exp(float(xj)))
        return values

    @abstractmethod
    def residual(self, x: np.ndarray) -> np.ndarray:
        """The standardised residual at ln factors ``x``."""

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """dr/dx by central differences."""
        return central_jacobian(self.residual, x)

    def relative_sensitivity(self, x: np.ndarray) -> np.ndarray:
        return self.jacobian(x)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        low = np.array([_ln(g.factor_bounds[0]) for g in self.groups])
        high = np.array([_ln(g.factor_bounds[1]) for g in self.groups])
        return low, high

    def check_identifiable(self, sensitivity: np.ndarray | None = None) -> None:
        """ConfigError naming the groups the data cannot tell apart."""
        s = self.relative_sensitivity(self.start()) if sensitivity is None else sensitivity
        rows = s.shape[0]
        if s.shape[0] > s.shape[1]:  # many samples: R of s = QR has its singular vectors
            s = np.asarray(np.linalg.qr(s, mode="r"))
        _, singular, vt = np.linalg.svd(s, full_matrices=True)
        rank = int(np.sum(singular > RANK_TOLERANCE * singular.max())) if singular.size else 0
        n = len(self.groups)
        if rank == n:
            return
        null = vt[rank:]
        mixed = [g.text for j, g in enumerate(self.groups) if np.max(np.abs(null[:, j])) > 0.05]
        raise ConfigError(
            f"--param: {n} parameters from {rows} {self.measured_what} (rank {rank} of "
            f"their relative sensitivities): cannot tell apart {', '.join(mixed)}; "
            f"fit fewer groups (e.g. one factor for several elements) or measure more "
            f"{self.more_what}"
        )

    def start(self) -> np.ndarray:
        low, high = self.bounds()
        return np.clip(np.zeros(len(self.groups)), low + 1e-12, high - 1e-12)

    def solve(self, x0: np.ndarray | None = None, **options: Any) -> np.ndarray:
        """The bounded least-squares optimum (ln factors); ``fitted_values`` set from it."""
        n = len(self.groups)
        settings: dict[str, Any] = {
            "jac": "3-point",
            "xtol": 1e-15,
            "ftol": 1e-15,
            "gtol": 1e-15,
            "max_nfev": 200 * (n + 1),
        } | options
        solution = scipy.optimize.least_squares(
            self.residual, self.start() if x0 is None else x0, bounds=self.bounds(), **settings
        )
        x = np.asarray(solution.x)
        self.fitted_values = self.values_at(x)
        return x

    def parameters(
        self, x: np.ndarray, covariance: np.ndarray, sensitivity: np.ndarray
    ) -> dict[str, Any]:
        """The issue's keys: parameters (initial, value, ci95, factor, factor_ci95),
        correlation, condition_number."""
        sd = np.sqrt(np.maximum(np.diag(covariance), 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            correlation = covariance / np.outer(sd, sd)
        if sensitivity.shape[0] > sensitivity.shape[1]:
            sensitivity = np.asarray(np.linalg.qr(sensitivity, mode="r"))
        singular = np.linalg.svd(sensitivity, compute_uv=False)
        rows = []
        for g, xj, sj in zip(self.groups, x, sd, strict=True):
            factor, lo, hi = math.exp(xj), math.exp(xj - Z95 * sj), math.exp(xj + Z95 * sj)
            rows.append(
                {
                    "name": g.text,
                    "initial": g.shown(1.0),
                    "value": g.shown(factor),
                    "ci95": [g.shown(lo), g.shown(hi)],
                    "factor": factor,
                    "factor_ci95": [lo, hi],
                }
            )
        return {
            "parameters": rows,
            "correlation": correlation.tolist(),
            "condition_number": float(singular.max() / singular.min()),
        }


def central_jacobian(residual: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    columns = []
    for j in range(len(x)):
        dx = np.zeros_like(x)
        dx[j] = STEP
        columns.append((residual(x + dx) - residual(x - dx)) / (2 * STEP))
    return np.column_stack(columns)


def _ln(bound: float) -> float:
    """ln of a factor bound; a lower bound of 0 (a mass that may vanish) is -inf."""
    return -math.inf if bound <= 0.0 else math.log(bound)
