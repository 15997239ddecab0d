"""Modal updating: factors on parameter groups fitted to measured natural frequencies (and
damping ratios where their sigma is stated) by bounded least squares on log scale.

Residual per paired mode: r = (f_model - f_meas) / sigma_f, with f_model = |s| / 2 pi of the
model's pole (:func:`pole_hz`), and (zeta_model - zeta_meas) / sigma_zeta where the file
states both. The unknowns are x_j = ln(factor_j), so the intervals are those of the factors'
logarithms: cov(x) = (J^T J)^-1 with J = dr/dx at the optimum (standardised residuals), and
where any sigma is the default (1 % of f, not stated) and there are more residuals than
groups, scaled by max(1, ||r||^2 / (m - n)): a scatter about the fit larger than the default
widens the intervals, a smaller one (exact data) does not narrow them below what the
default states. factor_ci95 = exp(x +- 1.96 sd(x)).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vib_twin.calibration.fit import LnFactorFit
from vib_twin.calibration.groups import ParameterGroup
from vib_twin.calibration.measured_modes import (
    DEFAULT_FREQUENCY_SIGMA,
    MeasuredMode,
    check_paired,
    pair_modes,
    pole_hz,
)
from vib_twin.config import ParameterValue
from vib_twin.models.modes import Mode

ModesOf = Callable[[Mapping[str, ParameterValue]], list[Mode]]


@dataclass(frozen=True)
class ModalData:
    """The measured quantities, their sigmas and which of them are stated."""

    modes: tuple[MeasuredMode, ...]

    def targets(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """(measured values, their sigmas, every sigma stated)."""
        y: list[float] = []
        sigma: list[float] = []
        stated = True
        for m in self.modes:
            y.append(m.frequency_hz)
            sigma.append(m.sigma_hz)
            stated &= m.frequency_std_hz is not None
            if m.damping_ratio is not None and m.damping_std is not None:
                y.append(m.damping_ratio)
                sigma.append(m.damping_std)
        return np.array(y), np.array(sigma), stated


class ModalFit(LnFactorFit):
    more_what = "modes"

    def __init__(
        self,
        modes_of: ModesOf,
        values: Mapping[str, ParameterValue],
        groups: Sequence[ParameterGroup],
        data: ModalData,
        source: Path,
    ) -> None:
        super().__init__(dict(values), groups)
        self.modes_of, self.data = modes_of, data
        model = modes_of(values)
        check_paired(source, data.modes, model)
        self.initial_pairs = pair_modes(data.modes, model)
        self.y, self.sigma, self.stated = data.targets()

    def predicted(self, x: np.ndarray) -> np.ndarray:
        """The model's value of each measured quantity at ln-factors ``x``."""
        model = self.modes_of(self.values_at(x))
        pairs = pair_modes(self.data.modes, model)
        out: list[float] = []
        for mode, index, first in zip(self.data.modes, pairs, self.initial_pairs, strict=True):
            paired = model[first if index is None else index]  # type: ignore[index]
            out.append(pole_hz(paired))
            if mode.damping_ratio is not None and mode.damping_std is not None:
                assert paired.damping_ratio is not None
                out.append(paired.damping_ratio)
        return np.array(out)

    def residual(self, x: np.ndarray) -> np.ndarray:
        return np.asarray((self.predicted(x) - self.y) / self.sigma)

    def relative_sensitivity(self, x: np.ndarray) -> np.ndarray:
        """d ln y / d ln p: rows by the model's values, columns already per ln factor."""
        return np.asarray(self.jacobian(x) * (self.sigma / self.predicted(x))[:, None])

    def run(self) -> dict[str, Any]:
        self.check_identifiable()
        before = self.predicted(np.zeros(len(self.groups)))
        x = self.solve()
        return self._result(x, before)

    def _result(self, x: np.ndarray, before: np.ndarray) -> dict[str, Any]:
        n, m = len(self.groups), len(self.y)
        r = self.residual(x)
        j = self.jacobian(x)
        chi2 = float(r @ r)
        scale = max(1.0, chi2 / (m - n)) if not self.stated and m > n else 1.0
        covariance = np.linalg.pinv(j.T @ j) * scale
        after = self.predicted(x)
        rows, k = [], 0
        for mode in self.data.modes:
            rows.append(
                {
                    "dominant": mode.dominant,
                    "measured_hz": mode.frequency_hz,
                    "sigma_hz": mode.sigma_hz,
                    "initial_hz": float(before[k]),
                    "model_hz": float(after[k]),
                    "error_percent": 100.0 * (after[k] - mode.frequency_hz) / mode.frequency_hz,
                }
            )
            k += 2 if mode.damping_ratio is not None and mode.damping_std is not None else 1
        sigma_note = (
            "stated"
            if self.stated
            else f"default {100 * DEFAULT_FREQUENCY_SIGMA:g} % of f where not stated"
            + (", scaled by max(1, reduced chi^2)" if m > n else " (no residual dof to scale by)")
        )
        return self.parameters(x, covariance, self.relative_sensitivity(x)) | {
            "fit": {
                "modes": rows,
                "chi2": chi2,
                "dof": m - n,
                "sigma": sigma_note,
                "covariance_scale": scale,
                "frequency": "|s| / 2 pi of the model's poles",
            },
        }
