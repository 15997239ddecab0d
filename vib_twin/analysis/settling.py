"""Settling after a disturbance and vibration-criterion (VC) class of a precision platform.

Written for the pneumatic isolation table disturbed by an XY stage move, but generic: any
single channel (table_x ... table_yaw, m or rad) that is disturbed by a move ending at a
known time ``move_end``.

Settling (``settling_time``)
    The final value is ``final_value`` if given, else the mean of the response over the
    last 10 % of the record, but over at least the last FINAL_WINDOW_MIN_S = 0.5 s (short
    records); a window reaching back before ``move_end`` is refused (pass ``final_value``
    then) rather than averaged over the move itself. The settling time is the
    time from ``move_end`` until the response enters the band final +/- tolerance and stays
    in it to the end of the record, i.e. (last time t >= move_end at which
    |response - final| > tolerance) - move_end. The crossing is interpolated linearly
    between the two samples that straddle the band edge, so it has sub-sample accuracy
    (exact for a piecewise-linear response). It is 0.0 if the response never leaves the
    band after ``move_end`` (an interpolated crossing before ``move_end`` counts as 0). A
    response still outside the band at the last sample has not settled within the record:
    ``settled`` is False and ``settling_time`` is ``math.inf`` (not NaN: inf compares
    correctly with a specification, ``result.settling_time <= spec`` is False and
    ``> spec`` is True), and ``message`` says why.

Vibration criteria (``third_octave_velocity``, ``vc_class``)
    One-third-octave band r.m.s. velocity spectrum with the IEC 61260 base-10 centre
    frequencies fc = 10^(n/10) Hz and exact band edges fc 10^(+/-1/20). The band values
    come from the periodogram of the whole record (rectangular window, mean removed,
    one-sided, as ``spectra.total_power``), each bin counted in the band whose edges
    [lower, upper) contain it, so Parseval holds exactly: the band mean squares of a signal
    band-limited to the covered range add up to its variance. Welch averaging is not used:
    its tapered segments would weight a transient (the move) by where it falls in the
    record. The rectangular window leaks a tone that does not complete a whole number of
    cycles in the record into neighbouring bins (side-lobe amplitude falls as 1/offset), so
    up to a few per cent of such a tone's power can land in the adjacent bands.

    The generic VC curves of Gordon / Ungar (BBN) are used in their widely used simplified
    form: a constant r.m.s. velocity limit in every one-third-octave band from 1 to 80 Hz
    (VC-A 50, VC-B 25, VC-C 12.5, VC-D 6.25, VC-E 3.12 um/s). The original curves of VC-A
    and VC-B are flat in acceleration below 8 Hz (VC-A: 260 micro-g r.m.s. at 4-8 Hz, which
    is 50 um/s at 8 Hz and rises as 1/f below), i.e. looser there than this
    simplification, which is therefore conservative below 8 Hz for those two classes.
    The looser ISO 2631-2 / ASHRAE office and workshop curves are not included:
    ``vc_class`` answers 'worse than VC-A' beyond VC-A.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.spectra import (
    as_signal,
    check_sampling_rate,
    periodogram,
    sampling_rate_from_times,
)

FloatArray = NDArray[np.float64]

# --------------------------------------------------------------------------- settling

FINAL_FRACTION: Final = 0.10  # the final value is the mean over the last 10 % of the record
FINAL_WINDOW_MIN_S: Final = 0.5  # ... but over at least the last 0.5 s
RESIDUAL_WINDOW_S: Final = 1.0  # residual vibration: max deviation over the last 1 s


@dataclass(frozen=True)
class SettlingResult:
    """Settling of one channel after a move ending at ``move_end`` (units of the response).

    settling_time: s, as defined in the module docstring (``math.inf`` when not ``settled``).
    peak_during_move: max |response - response[0]| for t <= move_end, the excursion from
        the equilibrium at the start of the record.
    peak_after_move: max |response - final_value| for t > move_end.
    residual_amplitude: max |response - final_value| over the last RESIDUAL_WINDOW_S (1 s)
        of the record.
    message: one sentence on the outcome, for logs and reports.
    """

    settling_time: float
    settled: bool
    final_value: float
    tolerance: float
    peak_during_move: float
    peak_after_move: float
    residual_amplitude: float
    message: str


def _finite(name: str, value: float, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise AnalysisError(f"{name} must be a number ({what}), got {name}={value!r}") from exc
    if not math.isfinite(x):
        raise AnalysisError(f"{name} must be finite ({what}), got {name}={value!r}")
    return x


def settling_time(
    time: ArrayLike,
    response: ArrayLike,
    move_end: float,
    tolerance: float,
    final_value: float | None = None,
) -> SettlingResult:
    """Settling time, peaks and residual vibration of ``response`` after a move.

    ``time`` (s) uniformly sampled (``spectra.sampling_rate_from_times``); ``move_end`` (s)
    in the record, RESIDUAL_WINDOW_S of record after it; ``tolerance`` > 0, the half-width
    of the settling band in the units of the response.
    """
    t = as_signal(time, name="time", min_samples=2)
    fs = sampling_rate_from_times(t, name="time")
    x = as_signal(response, name="response", min_samples=2)
    if x.size != t.size:
        raise AnalysisError(
            f"response must have one sample per time stamp: response has {x.size} samples, "
            f"time has {t.size}"
        )
    tol = _finite("tolerance", tolerance, "half-width of the settling band, > 0")
    if tol <= 0.0:
        raise AnalysisError(
            f"tolerance must be > 0 (half-width of the settling band in the units of the "
            f"response), got tolerance={tolerance!r}"
        )
    t_end_move = _finite("move_end", move_end, "time in s at which the move ends")
    t0, t_end = float(t[0]), float(t[-1])
    slack = 1e-6 / fs  # rounding in time stamps, far below one sample
    if not t0 - slack <= t_end_move <= t_end + slack:
        raise AnalysisError(
            f"move_end must lie within the record [{t0:g}, {t_end:g}] s, got move_end={move_end!r}"
        )
    after = t_end - t_end_move
    if after < RESIDUAL_WINDOW_S - slack:
        raise AnalysisError(
            f"record too short after the move: it ends {after:g} s after move_end="
            f"{t_end_move:g} s; settling needs at least {RESIDUAL_WINDOW_S:g} s of record after "
            f"the move (the residual-vibration window): record longer"
        )

    if final_value is None:
        window = max(FINAL_FRACTION * (t_end - t0), FINAL_WINDOW_MIN_S)
        if after < window - slack:
            raise AnalysisError(
                f"record too short after the move to estimate the final value: the "
                f"final-value window (last {FINAL_FRACTION:.0%} of the record, at least "
                f"{FINAL_WINDOW_MIN_S:g} s) is {window:g} s but the record ends {after:g} s "
                f"after move_end={t_end_move:g} s; record longer after the move or pass "
                "final_value"
            )
        final = float(np.mean(x[t >= t_end - window - slack]))
    else:
        final = _finite("final_value", final_value, "the settled value of the response")

    d = x - final
    during = t <= t_end_move + slack
    peak_during = float(np.max(np.abs(x[during] - x[0])))
    peak_after = float(np.max(np.abs(d[~during])))
    residual = float(np.max(np.abs(d[t >= t_end - RESIDUAL_WINDOW_S - slack])))

    band = f"+/-{tol:g} of the final value {final:.6g}"
    outside = np.flatnonzero(np.abs(d) > tol)
    if outside.size and outside[-1] == d.size - 1:
        ts = math.inf
        settled = False
        message = (
            f"not settled: the response is still outside {band} at the end of the record "
            f"(t={t_end:g} s, deviation {d[-1]:.3g}); settling_time is inf: record longer"
            + (" or pass final_value" if final_value is None else "")
        )
    else:
        settled = True
        crossing = -math.inf
        if outside.size:
            k = int(outside[-1])
            # |d[k]| > tol >= |d[k + 1]|: d is linear in between, and the band edge it crosses
            # last is the one on the side of d[k].
            edge = math.copysign(tol, float(d[k]))
            s = (float(d[k]) - edge) / (float(d[k]) - float(d[k + 1]))
            crossing = float(t[k]) + s * (float(t[k + 1]) - float(t[k]))
        ts = max(crossing - t_end_move, 0.0)
        if ts == 0.0:
            message = f"settled: the response stays within {band} from the end of the move on"
        else:
            message = (
                f"settled {ts:.6g} s after the move (at t={t_end_move + ts:.6g} s) into {band}"
            )
    return SettlingResult(
        settling_time=ts,
        settled=settled,
        final_value=final,
        tolerance=tol,
        peak_during_move=peak_during,
        peak_after_move=peak_after,
        residual_amplitude=residual,
        message=message,
    )


# --------------------------------------------------------------------------- VC criteria

# Gordon / Ungar generic vibration criteria, r.m.s. velocity in m/s per one-third-octave
# band, simplified to flat over 1-80 Hz (see the module docstring). Loosest first.
VC_CRITERIA: Final = MappingProxyType(
    {"VC-A": 50e-6, "VC-B": 25e-6, "VC-C": 12.5e-6, "VC-D": 6.25e-6, "VC-E": 3.12e-6}
)
WORSE_THAN_VC_A: Final = "worse than VC-A"

# IEC 61260 / ISO 266 nominal (rounded) centre frequencies of one decade.
_NOMINAL_DECADE: Final = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)
# f_low / f_high select bands by centre frequency; a nominal value such as 1.6 (exact
# 1.585) or 80 (exact 79.43) must select its band, so allow 0.05 of a band step (1.16 %).
_BAND_SELECT_SLACK: Final = 0.05
_HALF_BAND: Final = 10.0 ** (1.0 / 20.0)


@dataclass(frozen=True, eq=False)
class ThirdOctaveSpectrum:
    """One-third-octave band r.m.s. spectrum (units of the input, m/s for velocity).

    Per band: ``band`` n (centre 10^(n/10) Hz), exact ``centre_hz``, ``nominal_hz`` (IEC
    61260 label, e.g. 31.5), edges ``lower_hz`` / ``upper_hz`` = fc 10^(-/+1/20), and
    ``rms``. A band narrower than the frequency resolution 1/T = fs / N of the record is not
    resolved and its ``rms`` is NaN. ``eq=False``: arrays have no single truth value.
    """

    band: NDArray[np.int64]
    centre_hz: FloatArray
    nominal_hz: FloatArray
    lower_hz: FloatArray
    upper_hz: FloatArray
    rms: FloatArray
    fs: float
    n_samples: int

    @property
    def resolution_hz(self) -> float:
        """Periodogram bin spacing 1/T = fs / N."""
        return self.fs / self.n_samples

    @property
    def resolved(self) -> NDArray[np.bool_]:
        """True for the bands at least one frequency bin wide (``rms`` not NaN)."""
        return np.isfinite(self.rms)


def _band_numbers(f_low: float, f_high: float) -> NDArray[np.int64]:
    lo = _finite("f_low", f_low, "lowest band centre in Hz")
    hi = _finite("f_high", f_high, "highest band centre in Hz")
    if lo <= 0.0:
        raise AnalysisError(f"f_low must be > 0 Hz (a band centre frequency), got f_low={lo:g}")
    if hi < lo:
        raise AnalysisError(f"f_high must be >= f_low, got f_low={lo:g} Hz, f_high={hi:g} Hz")
    first = math.ceil(10.0 * math.log10(lo) - _BAND_SELECT_SLACK)
    last = math.floor(10.0 * math.log10(hi) + _BAND_SELECT_SLACK)
    if last < first:
        raise AnalysisError(
            f"no one-third-octave band centre 10^(n/10) Hz lies in [f_low, f_high] = "
            f"[{lo:g}, {hi:g}] Hz; widen the range (e.g. 1 to 80 Hz)"
        )
    return np.arange(first, last + 1, dtype=np.int64)


def _nominal(n: int) -> float:
    return float(f"{_NOMINAL_DECADE[n % 10] * 10.0 ** (n // 10):.3g}")


def third_octave_velocity(
    velocity: ArrayLike, fs: float, f_low: float = 1.0, f_high: float = 80.0
) -> ThirdOctaveSpectrum:
    """One-third-octave band r.m.s. of ``velocity`` (m/s) sampled at ``fs`` Hz.

    Bands: every centre 10^(n/10) Hz from ``f_low`` to ``f_high`` (nominal values accepted:
    1 ... 80 Hz gives the 20 bands 1, 1.25, ..., 63, 80 Hz); ``fs`` at least twice the
    upper edge of the highest band. A record that resolves none of the bands is refused.
    """
    n_band = _band_numbers(f_low, f_high)
    centre = 10.0 ** (n_band / 10.0)
    lower, upper = centre / _HALF_BAND, centre * _HALF_BAND
    fs = check_sampling_rate(
        fs,
        minimum_hz=2.0 * float(upper[-1]),
        why=f"twice the upper edge of the {_nominal(int(n_band[-1])):g} Hz band",
    )
    x = as_signal(velocity, name="velocity", min_samples=2)
    n = x.size
    df = fs / n
    width = upper - lower
    if not np.any(width >= df):
        raise AnalysisError(
            f"velocity is too short: {n} samples at fs={fs:g} Hz is T={n / fs:g} s, a "
            f"frequency resolution 1/T={df:g} Hz wider than every band from "
            f"{_nominal(int(n_band[0])):g} to {_nominal(int(n_band[-1])):g} Hz (the widest "
            f"is {float(width[-1]):g} Hz): record at least {1.0 / float(width[-1]):g} s"
        )
    power = periodogram(x, 0, n // 2)
    freq = np.fft.rfftfreq(n, 1.0 / fs)
    # Bin k goes to the band whose [lower, upper) holds it; cumulative sums make it O(N).
    csum = np.concatenate(([0.0], np.cumsum(power)))
    i_lo = np.searchsorted(freq, lower, side="left")
    i_hi = np.searchsorted(freq, upper, side="left")
    mean_square = np.maximum(csum[i_hi] - csum[i_lo], 0.0)  # clip rounding below zero
    band_rms = np.where(width >= df, np.sqrt(mean_square), np.nan).astype(np.float64)
    nominal = np.array([_nominal(int(k)) for k in n_band], dtype=np.float64)
    for a in (n_band, centre, nominal, lower, upper, band_rms):
        a.setflags(write=False)  # frozen means frozen: no consumer edits a shared spectrum
    return ThirdOctaveSpectrum(
        band=n_band,
        centre_hz=centre,
        nominal_hz=nominal,
        lower_hz=lower,
        upper_hz=upper,
        rms=band_rms,
        fs=fs,
        n_samples=n,
    )


def vc_class(spectrum: ThirdOctaveSpectrum) -> str:
    """Most stringent VC class (VC_CRITERIA) whose limit every band of ``spectrum`` meets.

    A band meets a limit when its r.m.s. is <= the limit. Judged over the bands the
    spectrum holds (1-80 Hz by default). Returns WORSE_THAN_VC_A ('worse than VC-A') if a
    band exceeds VC-A. Every band must be resolved: an unresolved (NaN) band, too narrow
    for the record, might hide the worst level (the table's 1-3 Hz isolator modes), so it
    is refused rather than skipped.
    """
    levels = np.asarray(spectrum.rms, dtype=np.float64)
    if levels.size == 0:
        raise AnalysisError("spectrum has no bands; a VC class needs at least one")
    unresolved = ~np.isfinite(levels)
    if unresolved.any():
        labels = ", ".join(f"{f:g}" for f in np.asarray(spectrum.nominal_hz)[unresolved])
        width = float(np.min((spectrum.upper_hz - spectrum.lower_hz)[unresolved]))
        raise AnalysisError(
            f"spectrum has unresolved bands ({labels} Hz: narrower than the resolution "
            f"{spectrum.resolution_hz:g} Hz of a {spectrum.n_samples / spectrum.fs:g} s "
            f"record); a VC class needs every band: record at least "
            f"{1.0 / width:g} s or raise f_low"
        )
    worst = float(np.max(levels))
    for name, limit in sorted(VC_CRITERIA.items(), key=lambda item: item[1]):
        if worst <= limit:
            return name
    return WORSE_THAN_VC_A
