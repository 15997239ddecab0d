"""Modes from measurements: covariance-driven stochastic subspace identification (numpy/scipy).

One path serves both kinds of record. The outputs y (N, l) and, where the excitation is
recorded, the inputs u (N, m) are first decimated (zero-phase) to about
:data:`RATE_PER_TOP` times the band's top and every channel scaled to unit r.m.s. Per
segment of columns t the data-matrix products of Y_f = [y_{t+a}], Y_p = [y_{t-1-a}] and
U_f = [u_{t+a}] (a < i block rows) are summed; the segments' sums add up to the record's
exactly, so a bootstrap over segments costs no second pass. Output-only, the block Hankel
matrix is H = Y_f Y_p^T; input-output, the future inputs are projected out,
H = Y_f Y_p^T - Y_f U_f^T (U_f U_f^T)^-1 Y_p U_f^T (every block over the same columns: summed
lag-wise correlations leave several times the scatter). An SVD of H gives the observability
matrix of each model order, its shift the discrete state matrix, its eigenvalues the poles
s = ln(lambda) fs and its first block row the shapes at the sensors.

A pole is stable when the next lower order has one within 1 % in frequency, 5 % (or 0.005
absolute) in damping ratio and MAC >= 0.98; stable poles within the band are clustered and a
cluster found in at least half of the orders is a mode (median frequency and damping). sigma
of each frequency and damping ratio: the scatter over :data:`REPLICATES` block-bootstrap
replicates (the :data:`SEGMENTS` segments drawn with replacement), each replicate's poles
paired with the mode by frequency and MAC.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from vib_twin.errors import VibTwinError

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

RATE_PER_TOP = 3.5  # decimated rate / band top (a lower rate biases the top mode)
SEGMENTS = 20  # bootstrap blocks (segments of the record)
REPLICATES = 100  # bootstrap replicates
MAX_ORDER = 40  # highest model order of the stabilisation diagram
MAX_BLOCK_ROWS = 60
DF, DZ, DZ_ABS, DMAC = 0.01, 0.05, 0.005, 0.02  # stability between consecutive orders
MIN_SHARE = 0.5  # a mode: stable in at least this share of the orders
MAX_DAMPING = 0.95


class IdentificationError(VibTwinError):
    """A record or band modes cannot be identified from (one line, exit 2)."""


@dataclass(frozen=True)
class Pole:
    order: int
    frequency_hz: float
    damping_ratio: float
    stable: bool


@dataclass(frozen=True)
class IdentifiedMode:
    frequency_hz: float
    damping_ratio: float
    frequency_std_hz: float  # NaN: fewer than 3 replicates paired
    damping_std: float
    shape: dict[str, float]  # real, the largest component 1
    order: int  # the model order its shape is taken from


@dataclass(frozen=True)
class Identification:
    modes: list[IdentifiedMode]
    method: str
    rate_hz: float  # after decimation
    block_rows: int
    band: tuple[float, float]
    poles: list[Pole]  # the stabilisation diagram

    def as_dict(self) -> dict[str, object]:
        return {
            "modes": [
                {
                    "frequency_hz": m.frequency_hz,
                    "damping_ratio": m.damping_ratio,
                    "frequency_std_hz": m.frequency_std_hz,
                    "damping_std": m.damping_std,
                    "shape": m.shape,
                }
                for m in self.modes
            ],
            "method": self.method,
            "rate_hz": self.rate_hz,
            "block_rows": self.block_rows,
            "band_hz": list(self.band),
            "bootstrap": {"blocks": SEGMENTS, "replicates": REPLICATES},
        }


# --------------------------------------------------------------------------- preparing


def decimation_factor(fs: float, top_hz: float) -> int:
    """The largest integer q with fs / q >= RATE_PER_TOP * top_hz (1: no decimation)."""
    return max(1, int(fs // (RATE_PER_TOP * top_hz)))


def decimate(x: FloatArray, q: int) -> FloatArray:
    """Zero-phase decimation by ``q`` along axis 0, in stages of at most 10 (scipy's advice
    for its order-8 Chebyshev filter)."""
    out = np.asarray(x, dtype=float)
    for stage in (10, 8, 5, 4, 3, 2):
        while q % stage == 0 and q > 1:
            out = scipy.signal.decimate(out, stage, axis=0, zero_phase=True)
            q //= stage
    if q > 1:
        out = scipy.signal.decimate(out, q, axis=0, zero_phase=True)
    return np.ascontiguousarray(out)


def block_rows(fs: float, band: tuple[float, float], outputs: int) -> int:
    """Half a period of the band's bottom in lags, at least enough rows for MAX_ORDER."""
    low = int(np.ceil((MAX_ORDER + 2) / outputs))
    return int(min(max(low, round(0.5 * fs / band[0])), max(low, MAX_BLOCK_ROWS)))


def _unit_rms(x: FloatArray) -> FloatArray:
    x = x - x.mean(axis=0)
    return np.asarray(x / np.sqrt(np.mean(x * x, axis=0)))


# --------------------------------------------------------------------------- sums


@dataclass(frozen=True)
class HankelSums:
    """Per segment: Y_f Y_p^T, and with an input Y_f U_f^T, U_f U_f^T, Y_p U_f^T (of the
    unit-r.m.s. channels; :mod:`vib_twin.analysis.streamed_sums` makes them from a stream)."""

    fp: FloatArray  # (segments, il, il)
    fu: FloatArray | None  # (segments, il, im)
    uu: FloatArray | None
    pu: FloatArray | None


def _stack(x: FloatArray, t: NDArray[np.int64], shifts: range) -> FloatArray:
    return np.hstack([x[t + a] for a in shifts])


def _segment_sums(y: FloatArray, u: FloatArray | None, i: int, segments: int) -> HankelSums:
    cols = np.arange(i, y.shape[0] - i + 1)
    edges = np.linspace(0, cols.size, segments + 1).astype(int)
    fp, fu, uu, pu = [], [], [], []
    for b in range(segments):
        t = cols[edges[b] : edges[b + 1]]
        yf = _stack(y, t, range(i))
        yp = _stack(y, t - 1, range(0, -i, -1))
        fp.append(yf.T @ yp)
        if u is not None:
            uf = _stack(u, t, range(i))
            fu.append(yf.T @ uf)
            uu.append(uf.T @ uf)
            pu.append(yp.T @ uf)
    if u is None:
        return HankelSums(np.array(fp), None, None, None)
    return HankelSums(np.array(fp), np.array(fu), np.array(uu), np.array(pu))


def _hankel(sums: HankelSums, pick: NDArray[np.int64] | slice) -> FloatArray:
    h = sums.fp[pick].sum(axis=0)
    if sums.fu is None or sums.uu is None or sums.pu is None:
        return np.asarray(h)
    fu, uu, pu = sums.fu[pick].sum(axis=0), sums.uu[pick].sum(axis=0), sums.pu[pick].sum(axis=0)
    return np.asarray(h - fu @ np.linalg.lstsq(uu, pu.T, rcond=None)[0])


# --------------------------------------------------------------------------- poles


def _orders(
    h: FloatArray, outputs: int, fs: float, orders: Sequence[int]
) -> list[tuple[int, ComplexArray, ComplexArray]]:
    """(order, poles in the upper half plane with Re s < 0, shapes (poles, outputs))."""
    u, sv, _ = np.linalg.svd(h)
    out = []
    for n in orders:
        o = u[:, :n] * np.sqrt(sv[:n])
        a = np.linalg.lstsq(o[:-outputs], o[outputs:], rcond=None)[0]
        lam, psi = np.linalg.eig(a)
        with np.errstate(divide="ignore"):
            s = np.log(lam.astype(complex)) * fs
        keep = (s.imag > 0) & (s.real < 0) & np.isfinite(s)
        out.append((n, s[keep], (o[:outputs] @ psi[:, keep]).T))
    return out


def mac(a: ComplexArray, b: ComplexArray) -> FloatArray:
    """MAC of every row of ``a`` with every row of ``b``."""
    num = np.abs(a.conj() @ b.T) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=1), np.sum(np.abs(b) ** 2, axis=1))
    return np.asarray(num / np.where(den > 0, den, 1.0))


def _f_z(s: ComplexArray) -> tuple[FloatArray, FloatArray]:
    return np.abs(s) / (2 * np.pi), -s.real / np.abs(s)


@dataclass
class _Candidate:
    frequency_hz: float
    damping_ratio: float
    shape: ComplexArray
    order: int


def _stabilise(
    fits: list[tuple[int, ComplexArray, ComplexArray]], band: tuple[float, float]
) -> tuple[list[_Candidate], list[Pole]]:
    """The modes of a stabilisation diagram and the diagram itself."""
    poles: list[Pole] = []
    stable: list[_Candidate] = []
    for k, (n1, s1, p1) in enumerate(fits):
        f1, z1 = _f_z(s1)
        if k == 0 or len(fits[k - 1][1]) == 0:
            ok: NDArray[np.bool_] = np.zeros(len(s1), dtype=bool)
        else:
            _, s0, p0 = fits[k - 1]
            f0, z0 = _f_z(s0)
            m = mac(p1, p0)
            near = (
                (np.abs(f0[None] - f1[:, None]) <= DF * f1[:, None])
                & (np.abs(z0[None] - z1[:, None]) <= np.maximum(DZ * z1[:, None], DZ_ABS))
                & (m >= 1 - DMAC)
            )
            ok = np.asarray(near.any(axis=1))
        inside = (f1 >= band[0]) & (f1 <= band[1]) & (z1 < MAX_DAMPING)
        for j in np.flatnonzero(inside):
            poles.append(Pole(n1, float(f1[j]), float(z1[j]), bool(ok[j])))
            if ok[j]:
                stable.append(_Candidate(float(f1[j]), float(z1[j]), p1[j], n1))
    stable.sort(key=lambda c: c.frequency_hz)
    clusters: list[list[_Candidate]] = []
    for c in stable:
        for cluster in clusters:
            fc = float(np.median([q.frequency_hz for q in cluster]))
            same = mac(c.shape[None], cluster[0].shape[None])[0, 0] > 0.9
            if abs(c.frequency_hz - fc) <= 2 * DF * fc and same:
                cluster.append(c)
                break
        else:
            clusters.append([c])
    modes = []
    for cluster in clusters:
        if len({q.order for q in cluster}) < MIN_SHARE * (len(fits) - 1):
            continue
        f = np.array([q.frequency_hz for q in cluster])
        z = np.array([q.damping_ratio for q in cluster])
        fm, zm = float(np.median(f)), float(np.median(z))
        k = int(np.argmin(np.abs(f - fm) / fm + np.abs(z - zm)))
        modes.append(_Candidate(fm, zm, cluster[k].shape, cluster[k].order))
    modes.sort(key=lambda c: c.frequency_hz)
    return modes, poles


def _sigmas(
    mode: _Candidate, replicas: list[tuple[ComplexArray, ComplexArray]]
) -> tuple[float, float]:
    f, z = [], []
    for s, shapes in replicas:
        if len(s) == 0:
            continue
        fr, zr = _f_z(s)
        cost = np.abs(fr - mode.frequency_hz) / mode.frequency_hz
        cost = cost + 1 - mac(shapes, mode.shape[None])[:, 0]
        j = int(np.argmin(cost))
        if cost[j] < 0.1:
            f.append(fr[j])
            z.append(zr[j])
    if len(f) < 3:
        return float("nan"), float("nan")
    return float(np.std(f, ddof=1)), float(np.std(z, ddof=1))


def real_shape(shape: ComplexArray) -> FloatArray:
    """A complex shape rotated to its largest component, its real part divided by it."""
    k = int(np.argmax(np.abs(shape)))
    out = np.asarray((shape / shape[k]).real)
    out[k] = 1.0  # exactly: the quotient of a number by itself may round
    return out


# --------------------------------------------------------------------------- identify


def check_band(band: tuple[float, float], fs: float) -> None:
    if not 0 < band[0] < band[1] < fs / 2:
        raise IdentificationError(
            f"band {band[0]:g}-{band[1]:g} Hz is invalid; valid: 0 < FMIN < FMAX < "
            f"{fs / 2:g} Hz (Nyquist of the record)"
        )


def check_length(samples: int, fs: float, band: tuple[float, float], outputs: int) -> int:
    """The block rows for ``band``; IdentificationError if the record is too short for them."""
    i = block_rows(fs, band, outputs)
    columns = samples - 2 * i + 1
    if columns < max(SEGMENTS * 2 * i, 4 * i * outputs):
        seconds = max(SEGMENTS * 2 * i, 4 * i * outputs) / fs + 2 * i / fs
        raise IdentificationError(
            f"the record ({samples / fs:g} s at {fs:g} Hz) is too short for a band from "
            f"{band[0]:g} Hz ({i} block rows); it needs at least {seconds:.3g} s"
        )
    return i


def identify(
    y: FloatArray,
    fs: float,
    band: tuple[float, float],
    channels: Sequence[str],
    u: FloatArray | None = None,
    seed: int = 0,
) -> Identification:
    """Modes of the outputs ``y`` (N, l) sampled at ``fs`` (already decimated) within
    ``band``; input-output when ``u`` (N, m), the recorded excitation, is given."""
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != len(channels):
        raise IdentificationError(f"{y.shape} outputs for {len(channels)} channels")
    check_band(band, fs)
    rms = np.sqrt(np.mean((y - y.mean(axis=0)) ** 2, axis=0))
    if np.any(rms <= 0):
        bad = [c for c, r in zip(channels, rms, strict=True) if r <= 0]
        raise IdentificationError(f"channel {bad[0]} is constant: nothing to identify from it")
    outputs = y.shape[1]
    i = check_length(y.shape[0], fs, band, outputs)
    un = None if u is None else _unit_rms(np.asarray(u, dtype=float))
    sums = _segment_sums(_unit_rms(y), un, i, SEGMENTS)
    return identify_sums(sums, rms, fs, band, channels, i, seed)


def identify_sums(
    sums: HankelSums,
    rms: FloatArray,
    fs: float,
    band: tuple[float, float],
    channels: Sequence[str],
    i: int,
    seed: int = 0,
) -> Identification:
    """:func:`identify` from the segments' sums of ``i`` block rows (of channels of r.m.s.
    ``rms``, the shapes' scale)."""
    outputs = len(channels)
    orders = list(range(2, min(MAX_ORDER, i * outputs - 2) + 1, 2))
    fits = _orders(_hankel(sums, slice(None)), outputs, fs, orders)
    candidates, poles = _stabilise(fits, band)
    rng = np.random.default_rng(seed)
    draws = [rng.integers(0, SEGMENTS, SEGMENTS) for _ in range(REPLICATES)]
    needed = sorted({c.order for c in candidates})
    replicas = [_orders(_hankel(sums, d), outputs, fs, needed) for d in draws]
    modes = []
    for c in candidates:
        k = needed.index(c.order)
        sf, sz = _sigmas(c, [(rep[k][1], rep[k][2]) for rep in replicas])
        shape = real_shape(c.shape * rms)
        modes.append(
            IdentifiedMode(
                c.frequency_hz,
                c.damping_ratio,
                sf,
                sz,
                {name: float(v) for name, v in zip(channels, shape, strict=True)},
                c.order,
            )
        )
    kind = "input-output" if sums.fu is not None else "output-only"
    method = (
        f"covariance SSI, {kind}; block bootstrap over {SEGMENTS} segments, {REPLICATES} replicates"
    )
    return Identification(modes, method, fs, i, band, poles)


def identify_window(
    y: FloatArray,
    fs: float,
    band: tuple[float, float],
    channels: Sequence[str],
    u: FloatArray | None = None,
) -> Identification:
    """One window of samples at the recorded rate ``fs``: decimated for ``band`` (each window
    alone: zero-phase decimation of the whole record would depend on samples after the window),
    then :func:`identify`. The one path of ``identify --window --step`` and ``modal_tracker``,
    so a replay into the node gives the command's numbers."""
    q = decimation_factor(fs, band[1])
    ud = None if u is None else decimate(u, q)
    return identify(decimate(y, q), fs / q, band, channels, ud)


def windows(samples: int, fs: float, window_s: float, step_s: float) -> list[slice]:
    """Windows of ``window_s`` every ``step_s`` from the record's start, each whole."""
    n, step = int(round(window_s * fs)), int(round(step_s * fs))
    if window_s <= 0 or step_s <= 0 or step < 1:
        raise IdentificationError(
            f"--window {window_s:g} --step {step_s:g} is invalid; valid: both > 0 s, the step "
            f"at least one sample (1/{fs:g} s)"
        )
    if n > samples:
        raise IdentificationError(
            f"--window {window_s:g} s is longer than the record ({samples / fs:g} s)"
        )
    return [slice(a, a + n) for a in range(0, samples - n + 1, step)]
