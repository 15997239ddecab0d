"""Fitting a twin to measured time histories: the bags' measured inputs drive the model
(:class:`RecordModel`), the residual is on their measured outputs.

Whitening: each output channel of each record is divided by the standard deviation of its
measured samples (r.m.s. about the mean: an accelerometer's z reads g besides the motion),
so every channel weighs alike whatever its unit. The fit is then least squares on ln
factors (:class:`LnFactorFit`).

Intervals, two of them:

* sensitivities: cov(x) = A^-1 (J^T D J) A^-1, A = J^T J, D the residual variance of each
  channel about the fit (a sandwich: the whitening is a guess of the noise, the residual
  says what it is, channel by channel); exact for white noise.
* block bootstrap: each record cut into ``segments`` contiguous blocks (all channels
  together, so correlation within a block is kept), drawn with replacement per record;
  a replicate is the one Gauss-Newton step from the optimum on the redrawn sum of squares,
  x* = x - (J^T W J)^-1 J^T W r (W the draw counts), no model runs. The fit's model is
  smooth and the step a fraction of an interval, so the step is the replicate's optimum to
  the step's square. Percentile intervals of exp(x*). Measured over 50 noise seeds
  (3 s records, white sensor noise): the sensitivities' 95 % intervals held the hidden
  value 92-96 % of the time, the bootstrap's 86-96 % with 20 segments and 90-98 % with 50,
  the default. A segment must outlast the residual's correlation (model error on a field
  record, ~1 / (zeta omega) of its slowest mode): on short records the sensitivities'
  interval is the one to quote, the bootstrap's says whether it is too narrow.

Model runs per record and parameter vector (the Jacobian's 2n columns, the records) go to
a backend (:mod:`vib_twin.calibration.model_runs`) at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vib_twin.calibration.fit import STEP, Z95, LnFactorFit
from vib_twin.calibration.groups import ParameterGroup
from vib_twin.calibration.model_runs import Runs, serial_runs
from vib_twin.calibration.records import RecordModel
from vib_twin.config import ParameterValue

DEFAULT_SEGMENTS = 50
DEFAULT_BOOTSTRAP = 1000


class TimeFit(LnFactorFit):
    measured_what = "whitened samples"
    more_what = "outputs, or excite the modes the parameters move"

    def __init__(
        self,
        values: dict[str, ParameterValue],
        groups: Sequence[ParameterGroup],
        records: Sequence[RecordModel],
        runs: Runs | None = None,
        segments: int = DEFAULT_SEGMENTS,
    ) -> None:
        super().__init__(values, groups)
        self.records = tuple(records)
        self.runs = serial_runs(self.records) if runs is None else runs
        self.segments = segments
        self.scale = [_channel_scale(r.measured) for r in self.records]
        self.evaluations = 0

    def _predictions(self, xs: list[np.ndarray]) -> list[list[np.ndarray]]:
        """Per parameter vector, the prediction of every record (all on the backend)."""
        tasks = [(i, self.values_at(x)) for x in xs for i in range(len(self.records))]
        self.evaluations += len(tasks)
        out = self.runs(tasks)
        n = len(self.records)
        return [out[k * n : (k + 1) * n] for k in range(len(xs))]

    def _whitened(self, predictions: list[np.ndarray]) -> np.ndarray:
        parts = [
            ((p - r.measured) / s).ravel()
            for p, r, s in zip(predictions, self.records, self.scale, strict=True)
        ]
        return np.concatenate(parts)

    def residual(self, x: np.ndarray) -> np.ndarray:
        return self._whitened(self._predictions([np.asarray(x, dtype=float)])[0])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """dr/dx by central differences, the 2n model runs at once on the backend."""
        xs = []
        for j in range(len(x)):
            for sign in (1.0, -1.0):
                dx = np.zeros(len(x))
                dx[j] = sign * STEP
                xs.append(np.asarray(x, dtype=float) + dx)
        runs = [self._whitened(p) for p in self._predictions(xs)]
        return np.column_stack(
            [(runs[2 * j] - runs[2 * j + 1]) / (2 * STEP) for j in range(len(x))]
        )

    def run(self, bootstrap: int = DEFAULT_BOOTSTRAP, seed: int = 0) -> dict[str, Any]:
        # the start here, in this process: a pool's forked workers inherit the compiled
        # model kernels instead of compiling them again for every pool
        start = [r.predict(self.values_at(self.start())) for r in self.records]
        initial = self._whitened(start)
        j0 = self.jacobian(self.start())
        self.check_identifiable(j0)
        x = self.solve(jac=self.jacobian)
        r = self.residual(x)
        j = self.jacobian(x)
        covariance = self._sandwich(j, r)
        doc = self.parameters(x, covariance, j)
        doc["fit"] = {
            "nrmse": self._nrmse(r),
            "nrmse_initial": self._nrmse(initial),
            "whitening": "each channel / the standard deviation of its measured samples",
            "ci95": "sensitivities: sandwich A^-1 J^T D J A^-1, D each channel's residual "
            "variance about the fit",
            "samples": int(sum(rec.measured.shape[0] for rec in self.records)),
            "records": len(self.records),
            "model_runs": self.evaluations,
        }
        if bootstrap > 0:
            doc["fit"]["bootstrap"] = self._bootstrap(x, j, r, covariance, bootstrap, seed)
        return doc

    def _channel_rows(self) -> list[np.ndarray]:
        """Per record, each residual row's channel index (rows: samples x channels)."""
        return [
            np.tile(np.arange(rec.measured.shape[1]), rec.measured.shape[0]) for rec in self.records
        ]

    def _sandwich(self, j: np.ndarray, r: np.ndarray) -> np.ndarray:
        variance = np.empty_like(r)
        start = 0
        for channels in self._channel_rows():
            part = slice(start, start + channels.size)
            rr = r[part]
            for c in np.unique(channels):
                variance[part][channels == c] = np.mean(rr[channels == c] ** 2)
            start += channels.size
        a_inv = np.linalg.pinv(j.T @ j)
        return np.asarray(a_inv @ (j.T * variance) @ j @ a_inv)

    def _nrmse(self, r: np.ndarray) -> dict[str, float]:
        """Per channel (summed over the records), r.m.s. error / r.m.s. of the measured
        deviation: the whitened residual's r.m.s."""
        sums: dict[str, list[float]] = {}
        start = 0
        for rec, channels in zip(self.records, self._channel_rows(), strict=True):
            rr = r[start : start + channels.size]
            for c, name in enumerate(rec.channels):
                total = sums.setdefault(name, [0.0, 0.0])
                total[0] += float(np.sum(rr[channels == c] ** 2))
                total[1] += float(np.count_nonzero(channels == c))
            start += channels.size
        return {name: math.sqrt(s / n) for name, (s, n) in sums.items()}

    def _bootstrap(
        self,
        x: np.ndarray,
        j: np.ndarray,
        r: np.ndarray,
        covariance: np.ndarray,
        replicates: int,
        seed: int,
    ) -> dict[str, Any]:
        rng = np.random.default_rng(seed)
        # per record, its rows' segment (contiguous samples, all channels of a sample)
        blocks, start, offset = [], 0, 0
        for rec in self.records:
            samples, channels = rec.measured.shape
            k = max(1, min(self.segments, samples))
            segment = np.minimum(np.arange(samples) * k // samples, k - 1)
            blocks.append((start, np.repeat(segment, channels), k, offset))
            start += samples * channels
            offset += k
        # sums per segment of J^T J and J^T r: a replicate is their draw-weighted sum
        jj = np.zeros((offset, j.shape[1], j.shape[1]))
        jr = np.zeros((offset, j.shape[1]))
        for first, segment, k, off in blocks:
            rows = slice(first, first + segment.size)
            for s in range(k):
                pick = segment == s
                js, rs = j[rows][pick], r[rows][pick]
                jj[off + s] = js.T @ js
                jr[off + s] = js.T @ rs
        draws = np.empty((replicates, len(x)))
        for b in range(replicates):
            weight = np.zeros(offset)
            for _, _, k, off in blocks:
                weight[off : off + k] = np.bincount(rng.integers(0, k, k), minlength=k)
            a = np.tensordot(weight, jj, axes=1)
            g = weight @ jr
            draws[b] = x - np.linalg.lstsq(a, g, rcond=None)[0]
        lo, hi = np.percentile(draws, [2.5, 97.5], axis=0)
        sd = draws.std(axis=0, ddof=1)
        return {
            "replicates": replicates,
            "segments_per_record": [k for _, _, k, _ in blocks],
            "seed": seed,
            "method": "block bootstrap, one Gauss-Newton step per replicate",
            "parameters": [
                {
                    "name": g.text,
                    "factor_ci95": [math.exp(a), math.exp(b)],
                    "ci95": [g.shown(math.exp(a)), g.shown(math.exp(b))],
                    "ln_factor_sd": float(s),
                    "sensitivity_ln_factor_sd": float(sd_s),
                }
                for g, a, b, s, sd_s in zip(
                    self.groups, lo, hi, sd, np.sqrt(np.diag(covariance)), strict=True
                )
            ],
            "z95": Z95,
        }


def _channel_scale(measured: np.ndarray) -> np.ndarray:
    """Each channel's standard deviation (1 where it is constant: nothing to weigh by)."""
    sd = measured.std(axis=0)
    return np.where(sd > 0.0, sd, 1.0)
