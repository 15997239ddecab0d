"""ISO 2631-1:1997 frequency weighting and whole-body vibration metrics.

The weightings Wk (vertical, z) and Wd (horizontal, x/y) are built from their analog
definition (ISO 2631-1 Annex A, same parameters as ISO 8041), a product of second-order
sections in s = j 2 pi f:

    band-limiting high-pass  Hh = 1 / (1 + sqrt2 w1/s + (w1/s)^2)            f1 = 0.4 Hz
    band-limiting low-pass   Hl = 1 / (1 + sqrt2 s/w2 + (s/w2)^2)            f2 = 100 Hz
    a-v transition           Ht = (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2)
    upward step (Wk only)    Hs = (1 + s/(Q5 w5) + (s/w5)^2)
                                  / (1 + s/(Q6 w6) + (s/w6)^2) * (w5/w6)^2

    Wk: f3 = f4 = 12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91
    Wd: f3 = f4 = 2.0 Hz,  Q4 = 0.63, no upward step

(Hs tends to (f5/f6)^2 ~ 0.5 below the step and to 1 above it: Wk is ~0.5 at 1 Hz.)
These reproduce the Table 3 weighting factors of ISO 2631-1 evaluated at the nominal band
centre frequencies to better than 1 % (see test/test_iso2631.py).

The digital filter keeps the sections separate: each analog biquad goes through its own
bilinear transform into one row of an ``sos`` array for ``scipy.signal.sosfilt``. A single
(b, a) polynomial of the product has its poles clustered near z = 1 (0.4 Hz high-pass at a
kHz rate) and loses them to rounding above ~2 kHz; second-order sections do not.

Metrics on the weighted acceleration (ISO 2631-1 clause 6): overall r.m.s. a_w, running
r.m.s. and MTVV, VDV, crest factor; and the daily exposure A(8) against the whole-body
action and limit values of Directive 2002/44/EC.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from enum import StrEnum

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.spectra import as_signal, check_sampling_rate

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

F1_HZ = 0.4  # band-limiting high-pass corner
F2_HZ = 100.0  # band-limiting low-pass corner
Q_BUTTERWORTH = 1.0 / math.sqrt(2.0)

# Sampling-rate rule fs >= 4 f2 = 400 Hz: then the digital filter is within 3 % of the
# analog weighting over the whole 0.5-100 Hz band. Lower rates crush the band top against
# Nyquist, where the bilinear low-pass must reach zero.
MIN_FS_HZ = 4.0 * F2_HZ

GRAVITY_MS2 = 9.80665
TAU_RUNNING_RMS_S = 1.0  # ISO 2631-1 6.3.1: integration time of the running r.m.s.
# Weighted samples computed at once by ``whole_body_metrics``: bounds its working memory
# (a few blocks of 0.5 MB, whatever the record's length), not its result.
BLOCK_SAMPLES = 65_536
# A record starts mid-vibration but the filter starts from rest. The start-up transient
# dies with the slowest poles, the 0.4 Hz high-pass's exp(-2 pi 0.4 / sqrt2 t) = exp(-1.78 t):
# after 4 s less than 0.1 % of it is left. Metrics skip that settling interval.
SETTLING_S = 4.0

# EU Directive 2002/44/EC, Art. 3, whole-body vibration, daily exposure A(8) in m/s^2.
ACTION_VALUE_MS2 = 0.5
LIMIT_VALUE_MS2 = 1.15
REFERENCE_DURATION_H = 8.0

VERDICT_BELOW_ACTION = "below action value"
VERDICT_ABOVE_ACTION = "above action value"
VERDICT_ABOVE_LIMIT = "above limit value"


class Weighting(StrEnum):
    """ISO 2631-1 principal frequency weightings for health, comfort and perception."""

    WK = "Wk"  # z axis (vertical), seated / standing / recumbent
    WD = "Wd"  # x and y axes (horizontal)


@dataclass(frozen=True)
class _Params:
    f3: float
    f4: float
    q4: float
    step: tuple[float, float, float, float] | None = None  # upward step f5, Q5, f6, Q6


_PARAMS: dict[Weighting, _Params] = {
    Weighting.WK: _Params(f3=12.5, f4=12.5, q4=0.63, step=(2.37, 0.91, 3.35, 0.91)),
    Weighting.WD: _Params(f3=2.0, f4=2.0, q4=0.63),
}


@dataclass(frozen=True)
class _Section:
    """Analog biquad (b0 s^2 + b1 s + b2) / (a0 s^2 + a1 s + a2) and its prewarp frequency."""

    b: tuple[float, float, float]
    a: tuple[float, float, float]
    prewarp_hz: float


def _weighting(weighting: Weighting | str) -> Weighting:
    try:
        return Weighting(weighting)
    except ValueError:
        valid = ", ".join(repr(w.value) for w in Weighting)
        raise AnalysisError(f"weighting must be one of {valid}, got {weighting!r}") from None


def _sections(weighting: Weighting) -> list[_Section]:
    """Analog sections of ``weighting`` with the frequency each is prewarped at."""
    p = _PARAMS[weighting]
    w1, w2 = 2.0 * math.pi * F1_HZ, 2.0 * math.pi * F2_HZ
    w3, w4 = 2.0 * math.pi * p.f3, 2.0 * math.pi * p.f4
    q = Q_BUTTERWORTH
    # The bilinear transform squeezes frequencies, which makes the a-v transition's 1/f tail
    # fall short by ~ (pi/fs)^2 (f^2 - f4^2) / 3 near f2. Prewarping the low-pass at
    # sqrt(2 f2^2 - f4^2) instead of f2 raises its gain near f2 by the same amount, cancelling
    # that leading error at the band edge. At ~141 Hz it stays below 0.4 fs for every
    # accepted rate (fs >= MIN_FS_HZ).
    low_pass_prewarp = math.sqrt(2.0 * F2_HZ**2 - p.f4**2)
    sections = [
        # Polynomials in s (the high-pass multiplied through by s^2): no division by s at DC.
        _Section(b=(1.0, 0.0, 0.0), a=(1.0, w1 / q, w1 * w1), prewarp_hz=F1_HZ),
        _Section(b=(0.0, 0.0, w2 * w2), a=(1.0, w2 / q, w2 * w2), prewarp_hz=low_pass_prewarp),
        _Section(b=(0.0, w4 * w4 / w3, w4 * w4), a=(1.0, w4 / p.q4, w4 * w4), prewarp_hz=p.f4),
    ]
    if p.step is not None:
        f5, q5, f6, q6 = p.step
        w5, w6 = 2.0 * math.pi * f5, 2.0 * math.pi * f6
        # Times w6^2 top and bottom: the (w5/w6)^2 gain factor is then already included;
        # prewarped at the geometric centre of the step.
        sections.append(
            _Section(
                b=(1.0, w5 / q5, w5 * w5), a=(1.0, w6 / q6, w6 * w6), prewarp_hz=math.sqrt(f5 * f6)
            )
        )
    return sections


def _check_weighting_fs(fs: float, weighting: Weighting) -> float:
    return check_sampling_rate(
        fs,
        minimum_hz=MIN_FS_HZ,
        why=(
            f"4 x the {F2_HZ:g} Hz band-limiting corner, so that the digital {weighting.value} "
            f"weighting stays within 3 % of ISO 2631-1 Annex A up to {F2_HZ:g} Hz"
        ),
    )


def analog_weighting_response(weighting: Weighting | str, f_hz: ArrayLike) -> ComplexArray:
    """Complex analog weighting W(j 2 pi f) (product of the Annex A sections) at ``f_hz``."""
    w = _weighting(weighting)
    f = np.asarray(f_hz, dtype=np.float64)
    if not np.all(np.isfinite(f)):
        raise AnalysisError("f_hz must contain only finite frequencies in Hz")
    s = 2j * np.pi * f
    response = np.ones(f.shape, dtype=np.complex128)
    for sec in _sections(w):
        response *= np.polyval(sec.b, s) / np.polyval(sec.a, s)
    return response


def _bilinear_biquad(sec: _Section, fs: float) -> FloatArray:
    """One sos row [b0 b1 b2 1 a1 a2]: s = K (1 - z^-1)/(1 + z^-1), K = w_p / tan(w_p / 2 fs).

    K maps the prewarp frequency w_p exactly onto its digital counterpart.
    """
    wp = 2.0 * math.pi * sec.prewarp_hz
    k = wp / math.tan(wp / (2.0 * fs))
    k2 = k * k
    b0, b1, b2 = sec.b
    a0, a1, a2 = sec.a
    num = (b0 * k2 + b1 * k + b2, 2.0 * (b2 - b0 * k2), b0 * k2 - b1 * k + b2)
    den = (a0 * k2 + a1 * k + a2, 2.0 * (a2 - a0 * k2), a0 * k2 - a1 * k + a2)
    return np.array([*num, *den], dtype=np.float64) / den[0]


def weighting_sos(weighting: Weighting | str, fs: float) -> FloatArray:
    """Digital weighting filter as second-order sections (one row per analog section)."""
    w = _weighting(weighting)
    fs = _check_weighting_fs(fs, w)
    return np.vstack([_bilinear_biquad(sec, fs) for sec in _sections(w)])


def apply_weighting(
    signal: ArrayLike, fs: float, weighting: Weighting | str, start_at_rest: bool = False
) -> FloatArray:
    """Frequency-weighted time history of ``signal`` (causal).

    By default the filter starts from zero state, so the first ~SETTLING_S seconds carry a
    start-up transient. With ``start_at_rest`` it starts in the steady state of the first
    sample held for ever (sosfilt_zi scaled by x[0]): a record that starts at rest, as every
    twin run does from static equilibrium, then has no start-up transient whatever its
    offset (gravity, bias), and nothing needs to be skipped.
    """
    sos = weighting_sos(weighting, fs)
    x = as_signal(signal)
    zi = scipy.signal.sosfilt_zi(sos) * (x[0] if start_at_rest else 0.0)
    out, _ = scipy.signal.sosfilt(sos, x, zi=zi)
    return np.asarray(out, dtype=np.float64)


# --------------------------------------------------------------------------- metrics


def _window_samples(fs: float, tau: float) -> int:
    if not (math.isfinite(tau) and tau > 0.0):
        raise AnalysisError(f"tau must be a finite integration time > 0 s, got tau={tau!r}")
    n = round(tau * fs)
    if n < 1:
        raise AnalysisError(
            f"tau={tau:g} s is shorter than one sample at fs={fs:g} Hz; use tau >= {1 / fs:g} s"
        )
    return n


def running_rms(aw: ArrayLike, fs: float, tau: float = TAU_RUNNING_RMS_S) -> FloatArray:
    """Running r.m.s. with linear integration over ``tau`` s (ISO 2631-1 6.3.1, eq. 2).

    a_w(t0) = [1/tau * integral from t0 - tau to t0 of a_w(t)^2 dt]^(1/2), one value per
    complete window, i.e. for t0 at samples n-1 ... N-1 with n = round(tau fs).
    """
    fs = check_sampling_rate(fs)
    n = _window_samples(fs, tau)
    x = as_signal(aw, name="aw")
    if x.size < n:
        raise AnalysisError(
            f"aw has {x.size} samples ({x.size / fs:g} s), shorter than one running r.m.s. "
            f"window of tau={tau:g} s = {n} samples at fs={fs:g} Hz"
        )
    # Cumulative sum: O(N) for any window length (a direct convolution is O(N n)).
    csum = np.concatenate(([0.0], np.cumsum(x * x)))
    mean_sq = (csum[n:] - csum[:-n]) / n
    return np.sqrt(np.maximum(mean_sq, 0.0))  # clip rounding below zero


def mtvv(aw: ArrayLike, fs: float, tau: float = TAU_RUNNING_RMS_S) -> float:
    """Maximum transient vibration value: the largest running r.m.s. (ISO 2631-1 6.3.1)."""
    return float(np.max(running_rms(aw, fs, tau)))


def vdv(aw: ArrayLike, fs: float) -> float:
    """Fourth-power vibration dose value (integral of a_w^4 dt)^(1/4), m/s^1.75 (6.3.2)."""
    fs = check_sampling_rate(fs)
    x = as_signal(aw, name="aw")
    return float((np.sum(x**4) / fs) ** 0.25)


def crest_factor(aw: ArrayLike) -> float:
    """max|a_w| / a_w; NaN for an all-zero record, where it is undefined."""
    x = as_signal(aw, name="aw")
    level = float(np.sqrt(np.mean(x * x)))
    if level == 0.0:
        return math.nan
    return float(np.max(np.abs(x))) / level


def _check_exposure(exposure_hours: float, axis_factor: float) -> None:
    if not (math.isfinite(exposure_hours) and exposure_hours > 0.0):
        raise AnalysisError(
            "exposure_hours must be a finite daily exposure time > 0 h, got "
            f"exposure_hours={exposure_hours!r}"
        )
    if not (math.isfinite(axis_factor) and axis_factor > 0.0):
        raise AnalysisError(
            "axis_factor must be finite and > 0 (k = 1.4 for x/y, 1.0 for z), got "
            f"axis_factor={axis_factor!r}"
        )


def daily_exposure(
    a_w: float, exposure_hours: float = REFERENCE_DURATION_H, axis_factor: float = 1.0
) -> float:
    """A(8) = k a_w sqrt(T / 8 h), m/s^2 (Directive 2002/44/EC, Annex B; k = 1.4 x/y, 1 z)."""
    if not (math.isfinite(a_w) and a_w >= 0.0):
        raise AnalysisError(f"a_w must be a finite r.m.s. value >= 0 m/s^2, got a_w={a_w!r}")
    _check_exposure(exposure_hours, axis_factor)
    return axis_factor * a_w * math.sqrt(exposure_hours / REFERENCE_DURATION_H)


def exposure_verdict(a8: float) -> str:
    """Compare A(8) with the whole-body exposure action (0.5) and limit (1.15) values, m/s^2.

    A value counts as above only when it exceeds the threshold (the Directive acts "where
    the exposure action value is exceeded"), so exactly 0.5 m/s^2 is still below.
    """
    if not (math.isfinite(a8) and a8 >= 0.0):
        raise AnalysisError(f"a8 must be a finite daily exposure >= 0 m/s^2, got a8={a8!r}")
    if a8 > LIMIT_VALUE_MS2:
        return VERDICT_ABOVE_LIMIT
    if a8 > ACTION_VALUE_MS2:
        return VERDICT_ABOVE_ACTION
    return VERDICT_BELOW_ACTION


def weighted_blocks(
    signal: ArrayLike,
    fs: float,
    weighting: Weighting | str,
    start_at_rest: bool = False,
    block: int = BLOCK_SAMPLES,
) -> Iterator[FloatArray]:
    """``apply_weighting(signal - mean, ...)`` block by block, ``block`` samples each.

    The filter state is carried from one block to the next (``sosfilt``'s ``zi``), so the
    blocks joined are the whole-record output bit for bit, while only one block of it
    exists at a time.
    """
    sos = weighting_sos(weighting, fs)
    x = as_signal(signal)
    if int(block) != block or block < 1:
        raise AnalysisError(f"block must be a whole number of samples >= 1, got block={block!r}")
    size = int(block)
    mean = x.mean()
    zi = scipy.signal.sosfilt_zi(sos) * ((x[0] - mean) if start_at_rest else 0.0)
    for start in range(0, x.size, size):
        out, zi = scipy.signal.sosfilt(sos, x[start : start + size] - mean, zi=zi)
        yield np.asarray(out, dtype=np.float64)


@dataclass
class _WeightedSums:
    """The clause 6 metrics of a weighted signal fed block by block.

    The running r.m.s. is taken, as in ``running_rms``, from the cumulative sum of squares
    (the same sums in the same order, so MTVV is the whole-record value bit for bit); the
    last ``window`` + 1 cumulative sums are carried over to the next block.
    """

    window: int
    count: int = 0
    sum_squares: float = 0.0
    sum_fourth: float = 0.0
    peak: float = 0.0
    max_mean_square: float = -math.inf
    history: FloatArray = field(default_factory=lambda: np.zeros(1))  # C[h0 .. count]

    def add(self, aw: FloatArray) -> None:
        if aw.size == 0:
            return
        squares = aw * aw
        self.sum_squares += float(np.sum(squares))
        self.sum_fourth += float(np.sum(squares * squares))
        self.peak = max(self.peak, float(np.max(np.abs(aw))))
        cumulative = np.cumsum(np.concatenate((self.history[-1:], squares)))
        extended = np.concatenate((self.history[:-1], cumulative))  # C[h0 .. count + size]
        h0 = self.count + 1 - self.history.size
        n = self.window
        first = max(0, self.count + 1 - n - h0)  # windows ending in this block only
        if extended.size - n > first:
            mean_sq = (extended[first + n :] - extended[first:-n]) / n
            self.max_mean_square = max(self.max_mean_square, float(np.max(mean_sq)))
        self.count += aw.size
        self.history = extended[-(n + 1) :].copy()

    def rms(self) -> float:
        return math.sqrt(self.sum_squares / self.count)

    def mtvv(self) -> float:
        return math.sqrt(max(self.max_mean_square, 0.0))  # clip rounding below zero

    def crest_factor(self) -> float:
        level = self.rms()
        return math.nan if level == 0.0 else self.peak / level


@dataclass(frozen=True)
class WholeBodyMetrics:
    """ISO 2631-1 whole-body metrics of one axis and its 2002/44/EC exposure verdict.

    a_w, mtvv in m/s^2 (frequency-weighted, without the axis factor); vdv in m/s^1.75;
    a8 in m/s^2 (with the axis factor).
    """

    a_w: float
    mtvv: float
    vdv: float
    crest_factor: float
    a8: float
    verdict: str

    def as_dict(self) -> dict[str, float | str]:
        return asdict(self)


def whole_body_metrics(
    acceleration: ArrayLike,
    fs: float,
    weighting: Weighting | str = Weighting.WK,
    exposure_hours: float = REFERENCE_DURATION_H,
    axis_factor: float = 1.0,
    settling_s: float = SETTLING_S,
    start_at_rest: bool = False,
) -> WholeBodyMetrics:
    """Weight one axis of acceleration (m/s^2) and compute the ISO 2631-1 metrics.

    The record's mean is removed before weighting. The IMU signal includes gravity
    (9.80665 m/s^2 on z) and sensor bias; the weighting rejects DC in steady state anyway,
    but a filter starting from rest turns the offset into a 0.4 Hz transient of the order of
    g that would swamp a_w, MTVV, VDV and above all the crest factor. The cost is that
    content below ~1/record length is lost, which Wk/Wd suppress anyway.

    The first ``settling_s`` seconds of the weighted signal (start-up transient of the
    filter, present even without an offset) are left out of every metric. a_w, MTVV and the
    crest factor describe the rest; VDV is that part's dose scaled to the whole record
    duration (the settling interval is assumed to have the same fourth-power mean). So the
    record must last at least ``settling_s`` + 1 s (one running-r.m.s. window).

    The record is taken as representative of ``exposure_hours`` of daily exposure;
    ``axis_factor`` is k of the Directive (1.4 for x/y, 1.0 for z) and enters A(8) only.

    ``start_at_rest``: the record starts at rest (a twin run from static equilibrium); the
    filter then starts in steady state (see ``apply_weighting``) and ``settling_s`` is 0.
    """
    if start_at_rest:
        settling_s = 0.0
    w = _weighting(weighting)
    fs = _check_weighting_fs(fs, w)
    _check_exposure(exposure_hours, axis_factor)  # before any filtering work
    if not (math.isfinite(settling_s) and settling_s >= 0.0):
        raise AnalysisError(f"settling_s must be finite and >= 0 s, got settling_s={settling_s!r}")
    x = as_signal(acceleration, name="acceleration")
    n_settle = round(settling_s * fs)
    n_window = _window_samples(fs, TAU_RUNNING_RMS_S)
    if x.size < n_settle + n_window:
        raise AnalysisError(
            f"acceleration has {x.size} samples ({x.size / fs:g} s) at fs={fs:g} Hz; "
            f"whole-body metrics need at least {n_settle + n_window} samples: "
            f"settling_s={settling_s:g} s for the weighting filter to settle plus one "
            f"{TAU_RUNNING_RMS_S:g} s running r.m.s. window"
        )
    # Block by block (issue 6: memory independent of the record's length); the values are
    # those of the overall r.m.s. (ISO 2631-1 6.1), mtvv, vdv and crest_factor on the whole
    # weighted record.
    sums = _WeightedSums(n_window)
    skip = n_settle
    for block in weighted_blocks(x, fs, w, start_at_rest=start_at_rest):
        sums.add(block[skip:])
        skip = max(0, skip - block.size)
    level = sums.rms()
    a8 = daily_exposure(level, exposure_hours, axis_factor)
    return WholeBodyMetrics(
        a_w=level,
        mtvv=sums.mtvv(),
        vdv=(sums.sum_fourth / fs) ** 0.25 * (x.size / sums.count) ** 0.25,
        crest_factor=sums.crest_factor(),
        a8=a8,
        verdict=exposure_verdict(a8),
    )
