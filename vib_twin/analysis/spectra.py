"""Spectra of acceleration records: Welch PSD, band power, spectral peaks, r.m.s.

Also holds the input checks shared by the analysis layer (``as_signal``,
``check_sampling_rate``, ``sampling_rate_from_times``) so every analysis function refuses
bad records with the same precise messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from vib_twin.analysis.errors import AnalysisError

FloatArray = NDArray[np.float64]

DEFAULT_RESOLUTION_HZ = 0.25
MIN_SEGMENT_SAMPLES = 16  # below this a Hann-windowed segment has no usable resolution
# Welch segments transformed at once: bounds the working memory of a long record (a block
# of 128 segments of 4000 samples is 4 MB), not the result.
WELCH_BLOCK_SEGMENTS = 128


# --------------------------------------------------------------------------- input checks


def as_signal(signal: ArrayLike, name: str = "signal", min_samples: int = 1) -> FloatArray:
    """``signal`` as a 1-D float64 array of finite samples, or AnalysisError naming ``name``."""
    try:
        x = np.asarray(signal, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise AnalysisError(f"{name} must be a 1-D sequence of numbers; got {exc}") from exc
    if x.ndim != 1:
        raise AnalysisError(
            f"{name} must be 1-D (one channel), got an array of shape {x.shape}; "
            "analyse each axis separately"
        )
    if x.size < min_samples:
        raise AnalysisError(f"{name} must have at least {min_samples} samples, got {x.size}")
    bad = ~np.isfinite(x)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise AnalysisError(
            f"{name} has {int(bad.sum())} non-finite samples (first at index {first}: "
            f"{x[first]}); every sample must be finite: drop or interpolate gaps first"
        )
    return x


def check_sampling_rate(fs: float, minimum_hz: float = 0.0, why: str = "") -> float:
    """``fs`` as a float if it is finite, > 0 and >= ``minimum_hz`` (``why`` says why)."""
    try:
        value = float(fs)
    except (TypeError, ValueError) as exc:
        raise AnalysisError(f"fs must be a number in Hz, got {fs!r}") from exc
    if not math.isfinite(value) or value <= 0.0:
        raise AnalysisError(f"fs must be a finite sampling rate > 0 Hz, got fs={fs!r}")
    if value < minimum_hz:
        reason = f" ({why})" if why else ""
        raise AnalysisError(f"fs must be >= {minimum_hz:g} Hz{reason}, got fs={value:g} Hz")
    return value


def sampling_rate_from_times(
    time_s: ArrayLike, rel_tolerance: float = 0.01, name: str = "time_s"
) -> float:
    """Sampling rate of uniformly sampled timestamps (s), from the median step.

    Every step must lie within ``rel_tolerance`` of the median: the spectral and ISO 2631
    functions assume uniform sampling, and silently using a mean rate on a record with gaps
    or jitter would smear the spectrum. Resample such records first. Messages call the
    timestamps ``name``.
    """
    t = as_signal(time_s, name=name, min_samples=2)
    if not (math.isfinite(rel_tolerance) and rel_tolerance >= 0.0):
        raise AnalysisError(f"rel_tolerance must be finite and >= 0, got {rel_tolerance!r}")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        i = int(np.flatnonzero(dt <= 0.0)[0])
        raise AnalysisError(
            f"{name} must be strictly increasing; {name}[{i + 1}]={t[i + 1]!r} follows "
            f"{name}[{i}]={t[i]!r}"
        )
    step = float(np.median(dt))
    worst = float(np.max(np.abs(dt - step))) / step
    if worst > rel_tolerance:
        raise AnalysisError(
            f"{name} is not uniformly sampled: steps range from {dt.min():.6g} s to "
            f"{dt.max():.6g} s around a median of {step:.6g} s (deviation {worst:.1%} > "
            f"rel_tolerance {rel_tolerance:.1%}); resample to a uniform grid first"
        )
    return 1.0 / step


def _check_band(f_low: float, f_high: float, nyquist: float) -> tuple[float, float]:
    lo, hi = float(f_low), float(f_high)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise AnalysisError(f"f_low and f_high must be finite, got f_low={lo}, f_high={hi}")
    if lo < 0.0:
        raise AnalysisError(f"f_low must be >= 0 Hz, got f_low={lo:g}")
    if hi <= lo:
        raise AnalysisError(f"f_high must be > f_low, got f_low={lo:g} Hz, f_high={hi:g} Hz")
    if hi > nyquist * (1.0 + 1e-12):
        raise AnalysisError(
            f"f_high must be <= the Nyquist frequency {nyquist:g} Hz of this PSD, got "
            f"f_high={hi:g} Hz"
        )
    return lo, min(hi, nyquist)


# --------------------------------------------------------------------------- spectra


@dataclass(frozen=True, eq=False)
class Psd:
    """One-sided power spectral density (units^2/Hz) on a uniform frequency grid.

    ``eq=False``: arrays have no single truth value; compare fields with numpy instead.
    """

    frequency_hz: FloatArray
    psd: FloatArray
    fs: float
    nperseg: int

    @property
    def resolution_hz(self) -> float:
        """Frequency spacing fs / nperseg."""
        return self.fs / self.nperseg

    @property
    def nyquist_hz(self) -> float:
        return float(self.frequency_hz[-1])


def segment_length(n_samples: int, fs: float, resolution_hz: float) -> int:
    """Welch segment length: ceil(fs / resolution_hz) if the record holds one such segment,
    else the whole record (one segment, a coarser resolution).

    Not rounded to a power of two, so the resolution is the one asked for (0.25 Hz at
    fs = 1 kHz is 4000 samples). A shorter record is one segment of all its samples: a
    power-of-two segment would leave its tail out (the last 0.95 s of a 3 s record, where
    a bump may be).
    """
    wanted = math.ceil(fs / resolution_hz - 1e-9)
    if wanted <= n_samples:
        return max(wanted, MIN_SEGMENT_SAMPLES)
    return n_samples


def welch_psd(
    signal: ArrayLike,
    fs: float,
    resolution_hz: float = DEFAULT_RESOLUTION_HZ,
    nperseg: int | None = None,
    detrend: Literal["constant", "linear"] | None = "constant",
) -> Psd:
    """Welch PSD with a Hann window and 50 % overlap.

    The segment length is ``nperseg`` if given, else chosen by ``segment_length`` for a
    resolution of ``resolution_hz`` (default 0.25 Hz). ``detrend`` is applied per segment
    ('constant' removes gravity / offset from each segment; None keeps it).
    """
    fs = check_sampling_rate(fs)
    x = as_signal(signal, min_samples=MIN_SEGMENT_SAMPLES)
    if nperseg is None:
        res = float(resolution_hz)
        if not (math.isfinite(res) and res > 0.0):
            raise AnalysisError(f"resolution_hz must be finite and > 0 Hz, got {resolution_hz!r}")
        n = segment_length(x.size, fs, res)
    else:
        n = int(nperseg)
        if n != nperseg or not MIN_SEGMENT_SAMPLES <= n <= x.size:
            raise AnalysisError(
                f"nperseg must be an integer in [{MIN_SEGMENT_SAMPLES}, {x.size}] (the signal "
                f"length), got nperseg={nperseg!r}"
            )
    if detrend not in ("constant", "linear", None):
        raise AnalysisError(
            f"detrend must be 'constant', 'linear' or None, got detrend={detrend!r}"
        )
    f_arr, p_arr = _welch_blocks(x, fs, n, detrend)
    # Frozen means frozen: a shared PSD must not be edited in place by one consumer.
    f_arr.setflags(write=False)
    p_arr.setflags(write=False)
    return Psd(frequency_hz=f_arr, psd=p_arr, fs=fs, nperseg=n)


def _welch_blocks(
    x: FloatArray, fs: float, n: int, detrend: Literal["constant", "linear"] | None
) -> tuple[FloatArray, FloatArray]:
    """scipy's Welch average (Hann, 50 % overlap), ``WELCH_BLOCK_SEGMENTS`` segments at a
    time.

    The segments start every ``n - n // 2`` samples and the last whole one ends the record,
    as in scipy; each block is the stretch of the record its segments cover, and the mean of
    all the segments' periodograms is the count-weighted sum of the blocks' means. Every
    periodogram is scipy's own; only the order of the final additions differs (rounding).
    A record of one block is scipy's result as it is.
    """
    step = n - n // 2
    segments = (x.size - n) // step + 1
    total = np.zeros(n // 2 + 1)
    freq = total
    for first in range(0, segments, WELCH_BLOCK_SEGMENTS):
        count = min(WELCH_BLOCK_SEGMENTS, segments - first)
        f, pxx = scipy.signal.welch(
            x[first * step : (first + count - 1) * step + n],
            fs=fs,
            window="hann",
            nperseg=n,
            noverlap=n // 2,
            detrend=False if detrend is None else detrend,
            return_onesided=True,
            scaling="density",
        )
        freq = np.asarray(f, dtype=np.float64)
        if count == segments:
            return freq, np.asarray(pxx, dtype=np.float64)
        total += np.asarray(pxx, dtype=np.float64) * count
    return freq, total / segments


def band_power(psd: Psd, f_low: float = 0.0, f_high: float = 50.0) -> float:
    """Integral of the PSD over [f_low, f_high] (units^2): the "total power" in the band.

    Trapezoidal rule on the Welch grid; at the band edges the PSD is linearly interpolated,
    so the partial bins count by the fraction of the bin inside the band. This integrates
    the piecewise-linear PSD exactly, so adjacent bands add up to the whole.
    """
    f, p = psd.frequency_hz, psd.psd
    lo, hi = _check_band(f_low, f_high, float(f[-1]))
    inner = (f > lo) & (f < hi)
    grid = np.concatenate(([lo], f[inner], [hi]))
    values = np.concatenate(([np.interp(lo, f, p)], p[inner], [np.interp(hi, f, p)]))
    return float(np.trapezoid(values, grid))


def peak_frequencies(
    psd: Psd,
    count: int = 3,
    f_low: float = 0.5,
    f_high: float = 50.0,
    min_prominence_db: float = 6.0,
    dynamic_range_db: float = 60.0,
    refine: bool = True,
) -> list[float]:
    """Frequencies (Hz) of the ``count`` highest spectral peaks in [f_low, f_high].

    A peak is a local maximum of the PSD in dB that stands ``min_prominence_db`` above its
    surroundings (scipy.signal.find_peaks prominence). The spectrum is first floored at
    ``dynamic_range_db`` below the band's maximum, so the numerical noise floor of a clean
    record yields no peaks. Peaks are returned by descending PSD height; fewer than
    ``count`` if fewer qualify. A maximum on the first or last bin of the band is not a
    peak. With ``refine`` the frequency is refined by a parabola through the three dB values
    around the peak (sub-bin accuracy; exact for a tone on a bin centre).
    """
    if int(count) != count or count < 1:
        raise AnalysisError(f"count must be an integer >= 1, got count={count!r}")
    for name, value in (
        ("min_prominence_db", min_prominence_db),
        ("dynamic_range_db", dynamic_range_db),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise AnalysisError(f"{name} must be finite and > 0 dB, got {name}={value!r}")
    f, p = psd.frequency_hz, psd.psd
    lo, hi = _check_band(f_low, f_high, float(f[-1]))
    idx = np.flatnonzero((f >= lo) & (f <= hi))
    if idx.size < 3:
        raise AnalysisError(
            f"band [{lo:g}, {hi:g}] Hz holds {idx.size} PSD bins (resolution "
            f"{psd.resolution_hz:g} Hz); a peak needs at least 3: widen the band"
        )
    band = p[idx]
    top = float(band.max())
    if top <= 0.0:
        return []
    floor = top * 10.0 ** (-dynamic_range_db / 10.0)
    level_db = 10.0 * np.log10(np.maximum(band, floor))
    peaks, _ = scipy.signal.find_peaks(level_db, prominence=min_prominence_db)
    peaks = np.asarray(peaks, dtype=np.intp)
    order = peaks[np.argsort(band[peaks])[::-1]][: int(count)]
    df = psd.resolution_hz
    result: list[float] = []
    for k in order:
        offset = 0.0
        if refine:
            a, b, c = level_db[k - 1], level_db[k], level_db[k + 1]
            curvature = a - 2.0 * b + c
            if curvature < 0.0:
                offset = float(np.clip(0.5 * (a - c) / curvature, -0.5, 0.5))
        result.append(float(f[idx[k]]) + offset * df)
    return result


def rms(signal: ArrayLike, remove_mean: bool = True) -> float:
    """Root-mean-square of ``signal``; about its mean by default (drops gravity / offset)."""
    x = as_signal(signal)
    if remove_mean:
        x = x - x.mean()
    return float(np.sqrt(np.mean(x * x)))


def total_power(signal: ArrayLike, fs: float, f_low: float = 0.0, f_high: float = 50.0) -> float:
    """Mean square of the record's content between ``f_low`` and ``f_high`` (units^2).

    The paper's "total power" (the area under the auto-spectrum in the band). Computed from
    the periodogram of the whole record, rectangular window, mean removed, so Parseval holds
    exactly: over 0..fs/2 it is the variance. Welch averaging would not do for transient
    records such as a bump crossing: its tapered, overlapping segments weight the middle of
    the record more than its ends.
    """
    x = as_signal(signal, min_samples=2)
    fs = check_sampling_rate(fs)
    lo, hi = _check_band(f_low, f_high, fs / 2.0)
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    inside = np.flatnonzero((f >= lo) & (f <= hi))  # one run of bins: f increases
    if inside.size == 0:
        return 0.0
    return float(periodogram(x, int(inside[0]), int(inside[-1])).sum())


def periodogram(x: FloatArray, first: int, last: int) -> FloatArray:
    """Bins ``first`` to ``last`` of the one-sided periodogram of ``x``, mean removed, each
    bin the mean square of its content (rectangular window: the bins add up to the variance).

    Only those bins are kept past the FFT: the memory of a long record's spectrum once.
    """
    n = x.size
    power = np.abs(np.fft.rfft(x - x.mean())[first : last + 1]) ** 2 / n**2
    power[1 if first == 0 else 0 :] *= 2.0  # every bin but DC
    if n % 2 == 0 and last == n // 2:
        power[-1] /= 2.0  # the Nyquist bin has no negative-frequency twin
    return power
