"""Covariance SSI's segment sums from a record that arrives in blocks: the memory of a block.

:func:`vib_twin.analysis.identification.identify` holds the whole decimated record; here the
same sums are made as the samples stream past (``identify BAG`` of a long bag):

* :class:`BlockDecimator` decimates by ``q`` zero-phase block by block: each block is filtered
  with :data:`MARGIN` decimated samples of the record on either side (the order-8 Chebyshev
  filter's response to a sample has decayed far below rounding by then) and only its middle
  kept, so the samples are those of the whole record's decimation to rounding, and a block's
  edge is never a record's edge.
* :class:`StreamedSums` sums the data-matrix products of the raw samples less a reference
  (the first sample), with the first moments and the count of every segment; the global
  mean and r.m.s. are applied at the end: for block rows f, p and the mean m,
  sum (f - m)(p - m)^T = S_fp - s_f m^T - m s_p^T + n m m^T, then each channel divided by its
  r.m.s., exactly the sums of the unit-r.m.s. channels. Segment edges come from the record's
  length, known beforehand (the bag's message count), so they are the in-memory path's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vib_twin.analysis.identification import (
    SEGMENTS,
    FloatArray,
    HankelSums,
    IdentificationError,
    decimate,
)

MARGIN = 512  # decimated samples of context on each side of a block
COLUMNS = 4096  # columns stacked at once


@dataclass
class BlockDecimator:
    """Zero-phase decimation by ``q`` of samples given block by block (rows: time)."""

    q: int
    width: int
    _buffer: FloatArray = field(init=False)
    _start: int = 0  # recorded index of the buffer's first row (a multiple of q)
    _emitted: int = 0  # decimated samples given out

    def __post_init__(self) -> None:
        self._buffer = np.empty((0, self.width))

    def add(self, x: FloatArray, last: bool = False) -> FloatArray:
        """The decimated samples that ``x`` (and every block before it) completes."""
        buf = np.vstack([self._buffer, x]) if self._buffer.size else np.asarray(x, float)
        q, margin = self.q, MARGIN * self.q
        if not last and buf.shape[0] < self._emitted * q - self._start + 2 * margin + q:
            self._buffer = buf
            return np.empty((0, self.width))
        out = decimate(buf, q) if buf.shape[0] else np.empty((0, self.width))
        first = self._emitted - self._start // q  # the first new sample, in out's rows
        stop = out.shape[0] if last else (buf.shape[0] - margin) // q
        new = out[first:stop]
        self._emitted += new.shape[0]
        keep = max(0, (self._emitted * q - margin) - self._start)  # rows no longer needed
        keep -= keep % q
        self._buffer, self._start = buf[keep:], self._start + keep
        return np.ascontiguousarray(new)


@dataclass
class StreamedSums:
    """The segments' sums of ``i`` block rows over a record of ``samples`` decimated
    samples of ``outputs`` (and ``inputs``) channels, added in blocks of time."""

    samples: int
    outputs: int
    inputs: int
    i: int
    segments: int = SEGMENTS
    _tail_y: FloatArray = field(init=False)
    _tail_u: FloatArray = field(init=False)
    _seen: int = 0  # samples added
    _next: int = 0  # the next column t (global) to sum
    _ref_y: FloatArray | None = None
    _ref_u: FloatArray | None = None

    def __post_init__(self) -> None:
        i, ny, m, s = self.i, self.outputs, self.inputs, self.segments
        self._tail_y, self._tail_u = np.empty((0, ny)), np.empty((0, m))
        self._next = i
        cols = self.samples - 2 * i + 1
        self.edges = np.linspace(0, cols, s + 1).astype(int) + i  # column t bounds
        il, im = i * ny, i * m
        self.fp, self.sf, self.sp = np.zeros((s, il, il)), np.zeros((s, il)), np.zeros((s, il))
        self.fu, self.uu, self.pu = (
            np.zeros((s, il, im)),
            np.zeros((s, im, im)),
            np.zeros((s, il, im)),
        )
        self.su, self.n = np.zeros((s, im)), np.zeros(s)
        self.y1, self.y2 = np.zeros(ny), np.zeros(ny)  # over all samples, less the reference
        self.u1, self.u2 = np.zeros(m), np.zeros(m)
        self.low, self.high = np.full(ny, np.inf), np.full(ny, -np.inf)  # constant channels

    def add(self, y: FloatArray, u: FloatArray | None) -> None:
        if y.shape[0] == 0:
            return
        if self._ref_y is None:
            self._ref_y = y[0].copy()
            self._ref_u = np.zeros(self.inputs) if u is None else u[0].copy()
        u = np.empty((y.shape[0], 0)) if u is None else u
        if u.shape[0] != y.shape[0]:
            raise IdentificationError("the input and the outputs are not sampled together")
        self.low, self.high = (
            np.minimum(self.low, y.min(axis=0)),
            np.maximum(self.high, y.max(axis=0)),
        )
        assert self._ref_u is not None
        yc, uc = y - self._ref_y, u - self._ref_u
        self.y1 += yc.sum(axis=0)
        self.y2 += (yc * yc).sum(axis=0)
        self.u1 += uc.sum(axis=0)
        self.u2 += (uc * uc).sum(axis=0)
        ys, us = np.vstack([self._tail_y, yc]), np.vstack([self._tail_u, uc])
        base = self._seen - self._tail_y.shape[0]  # global index of ys[0]
        self._seen += y.shape[0]
        last_t = min(self._seen - self.i, self.samples - self.i)  # t + i - 1 < seen
        while self._next <= last_t:
            seg = int(np.searchsorted(self.edges, self._next, side="right")) - 1
            stop = min(last_t + 1, int(self.edges[seg + 1]), self._next + COLUMNS)
            self._sum(seg, np.arange(self._next, stop) - base, ys, us)
            self._next = stop
        keep = self._next - self.i - base  # rows still needed: from t - i on
        self._tail_y, self._tail_u = ys[keep:], us[keep:]

    def _sum(self, seg: int, t: NDArray[np.int64], y: FloatArray, u: FloatArray) -> None:
        i = self.i
        yf = np.hstack([y[t + a] for a in range(i)])
        yp = np.hstack([y[t - 1 - a] for a in range(i)])
        self.fp[seg] += yf.T @ yp
        self.sf[seg] += yf.sum(axis=0)
        self.sp[seg] += yp.sum(axis=0)
        self.n[seg] += t.size
        if self.inputs:
            uf = np.hstack([u[t + a] for a in range(i)])
            self.fu[seg] += yf.T @ uf
            self.uu[seg] += uf.T @ uf
            self.pu[seg] += yp.T @ uf
            self.su[seg] += uf.sum(axis=0)

    def constant(self) -> NDArray[np.bool_]:
        """Outputs that never changed (an axis the motion does not reach, noise-free)."""
        scale = np.maximum(1.0, np.maximum(np.abs(self.low), np.abs(self.high)))
        return np.asarray(self.high - self.low <= 1e-9 * scale)

    def result(self, keep: NDArray[np.bool_]) -> tuple[HankelSums, FloatArray]:
        """The unit-r.m.s. sums of the outputs ``keep`` (and every input), and their r.m.s."""
        if self._seen != self.samples:
            raise IdentificationError(
                f"the record held {self._seen} samples after decimation, its files said "
                f"{self.samples}"
            )
        n, i = self.samples, self.i
        mean_y, mean_u = self.y1 / n, self.u1 / n
        rms_y = np.sqrt(np.maximum(self.y2 / n - mean_y**2, 0.0))
        rms_u = np.sqrt(np.maximum(self.u2 / n - mean_u**2, 0.0))
        if self.inputs and np.any(rms_u <= 0):
            raise IdentificationError("an input channel is constant: it excites nothing")
        rows = np.concatenate([a * self.outputs + np.flatnonzero(keep) for a in range(i)])
        my, dy = np.tile(mean_y, i)[rows], 1 / np.tile(rms_y, i)[rows]
        mu, du = np.tile(mean_u, i), 1 / np.tile(rms_u, i)
        sf, sp = self.sf[:, rows], self.sp[:, rows]
        cnt = self.n[:, None, None]

        def centred(
            s: FloatArray, a: FloatArray, ma: FloatArray, b: FloatArray, mb: FloatArray
        ) -> FloatArray:
            """sum (x - ma)(z - mb)^T from sum x z^T, sum x (a), sum z (b)."""
            return np.asarray(
                s
                - a[:, :, None] * mb[None, None, :]
                - ma[None, :, None] * b[:, None, :]
                + cnt * np.outer(ma, mb)[None]
            )

        fp = centred(self.fp[:, rows][:, :, rows], sf, my, sp, my) * np.outer(dy, dy)
        if not self.inputs:
            return HankelSums(fp, None, None, None), rms_y[keep]
        su = self.su
        fu = centred(self.fu[:, rows], sf, my, su, mu) * np.outer(dy, du)
        uu = centred(self.uu, su, mu, su, mu) * np.outer(du, du)
        pu = centred(self.pu[:, rows], sp, my, su, mu) * np.outer(dy, du)
        return HankelSums(fp, fu, uu, pu), rms_y[keep]
