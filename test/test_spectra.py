"""Spectra of acceleration records: Parseval, tones, peaks, r.m.s. and bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import signal

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.spectra import (
    Psd,
    band_power,
    peak_frequencies,
    rms,
    sampling_rate_from_times,
    segment_length,
    welch_psd,
)

FS = 1000.0


def tone(
    amplitude: float, f_hz: float, duration_s: float, phase: float = 0.0
) -> NDArray[np.float64]:
    t = np.arange(round(duration_s * FS)) / FS
    return amplitude * np.sin(2.0 * np.pi * f_hz * t + phase)


def flat_psd(level: float, fs: float = 100.0, nperseg: int = 400) -> Psd:
    f = np.arange(nperseg // 2 + 1) * fs / nperseg
    return Psd(frequency_hz=f, psd=np.full(f.size, level), fs=fs, nperseg=nperseg)


# --------------------------------------------------------------------------- Welch PSD


def test_segment_length_rule() -> None:
    # 0.25 Hz when the record holds such a segment (not rounded to a power of two)...
    assert segment_length(60_000, 1000.0, 0.25) == 4000
    assert welch_psd(np.zeros(60_000) + tone(1.0, 5.0, 60.0), FS).resolution_hz == 0.25
    # ...else one segment of the whole record: no sample left out.
    assert segment_length(3000, 1000.0, 0.25) == 3000
    assert segment_length(4096, 1000.0, 0.25) == 4000
    assert segment_length(100, 1000.0, 0.25) == 100
    short = welch_psd(tone(1.0, 5.0, 3.0), FS)
    assert short.nperseg == 3000
    assert short.resolution_hz == pytest.approx(1000.0 / 3000)


def test_a_short_record_s_psd_holds_its_tail() -> None:
    """A 3 s record quiet but for a 10 Hz burst in its last 0.8 s (a bump at the end): its
    one segment's PSD integrates to the Hann-windowed mean square of the whole record
    (Parseval), where a power-of-two segment of 2048 samples saw nothing."""
    t = np.arange(3000) / FS
    x = np.where(t >= 2.2, np.sin(2 * np.pi * 10.0 * t), 0.0)
    psd = welch_psd(x, FS)
    w = signal.get_window("hann", x.size)
    xd = x - x.mean()
    windowed = float(np.sum((w * xd) ** 2) / np.sum(w**2))
    assert float(np.sum(psd.psd) * psd.resolution_hz) == pytest.approx(windowed, rel=1e-9)
    assert windowed > 0.01
    assert welch_psd(tone(1.0, 5.0, 3.0), FS, nperseg=500).resolution_hz == 2.0


def test_psd_is_read_only() -> None:
    psd = welch_psd(tone(1.0, 5.0, 10.0), FS)
    with pytest.raises(ValueError):
        psd.psd[0] = 1.0
    assert psd.frequency_hz[-1] == psd.nyquist_hz == 500.0


def test_parseval_white_noise_band_power_equals_variance() -> None:
    rng = np.random.default_rng(11)
    x = 2.0 + rng.normal(0.0, 0.7, round(600 * FS))  # offset: removed by the detrend
    power = band_power(welch_psd(x, FS), 0.0, FS / 2.0)
    assert power == pytest.approx(float(np.var(x)), rel=0.03)  # measured: 0.01 %


@pytest.mark.parametrize(("f_hz", "phase"), [(10.0, 0.0), (10.13, 0.4)])  # on / off a bin
def test_sine_power_is_half_amplitude_squared(f_hz: float, phase: float) -> None:
    amplitude = 1.5
    psd = welch_psd(tone(amplitude, f_hz, 60.0, phase), FS)
    assert band_power(psd, 0.0, 50.0) == pytest.approx(amplitude**2 / 2.0, rel=0.02)
    assert band_power(psd, 20.0, 50.0) < 1e-6 * amplitude**2 / 2.0
    # the Hann main lobe is +-2 bins (0.5 Hz): all the power is within 9-11.2 Hz
    assert band_power(psd, 9.0, 11.2) == pytest.approx(amplitude**2 / 2.0, rel=1e-4)


def test_band_power_counts_partial_edge_bins() -> None:
    psd = flat_psd(0.01)  # 0.25 Hz bins
    # edges off the grid: exactly level x bandwidth, not a whole number of bins
    assert band_power(psd, 1.1, 7.37) == pytest.approx(0.01 * 6.27, rel=1e-12)
    assert band_power(psd, 0.0, 50.0) == pytest.approx(0.5, rel=1e-12)
    # adjacent bands add up to their union
    real = welch_psd(np.random.default_rng(2).normal(size=20_000), FS)
    parts = band_power(real, 0.0, 12.3) + band_power(real, 12.3, 50.0)
    assert parts == pytest.approx(band_power(real, 0.0, 50.0), rel=1e-12)


# --------------------------------------------------------------------------- peaks


def two_tones(f1: float, f2: float, noise: float = 0.0) -> NDArray[np.float64]:
    x = tone(1.0, f1, 60.0) + tone(0.5, f2, 60.0, phase=1.0)
    return x + np.random.default_rng(5).normal(0.0, noise, x.size)


def test_peak_frequencies_of_two_sines() -> None:
    peaks = peak_frequencies(welch_psd(two_tones(3.0, 17.0, noise=0.3), FS))
    assert len(peaks) >= 2
    assert peaks[:2] == pytest.approx([3.0, 17.0], abs=0.01)  # descending by PSD height


def test_peak_frequencies_clean_record_has_no_floor_peaks() -> None:
    # Without noise the PSD far from the tones is rounding noise; the dynamic-range floor
    # keeps it from producing "peaks".
    assert peak_frequencies(welch_psd(two_tones(3.0, 17.0), FS), count=5) == [3.0, 17.0]


def test_peak_frequencies_refine_between_bins() -> None:
    psd = welch_psd(two_tones(3.1, 17.05, noise=0.1), FS)
    assert peak_frequencies(psd, count=2) == pytest.approx([3.1, 17.05], abs=0.01)
    assert peak_frequencies(psd, count=2, refine=False) == [3.0, 17.0]  # 0.25 Hz grid


def test_peak_frequencies_band_and_count() -> None:
    psd = welch_psd(two_tones(3.0, 17.0, noise=0.1), FS)
    assert peak_frequencies(psd, count=1) == pytest.approx([3.0], abs=0.01)
    assert peak_frequencies(psd, f_low=5.0, f_high=50.0) == pytest.approx([17.0], abs=0.01)
    assert peak_frequencies(Psd(psd.frequency_hz, np.zeros(psd.psd.size), FS, 4000)) == []


# --------------------------------------------------------------------------- rms, timing


def test_rms() -> None:
    x = 9.80665 + tone(2.0, 7.0, 10.0)
    assert rms(x) == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-3)
    assert rms(x, remove_mean=False) == pytest.approx(math.sqrt(9.80665**2 + 2.0), rel=1e-3)


def test_sampling_rate_from_times() -> None:
    t = 100.0 + np.arange(1000) / 250.0
    assert sampling_rate_from_times(t) == pytest.approx(250.0)
    jitter = t + np.random.default_rng(0).uniform(-1e-5, 1e-5, t.size)  # +-0.25 % of a step
    assert sampling_rate_from_times(jitter) == pytest.approx(250.0, rel=1e-3)
    gap = np.delete(t, 500)
    with pytest.raises(AnalysisError, match=r"time_s is not uniformly sampled.*0.008 s"):
        sampling_rate_from_times(gap)
    with pytest.raises(AnalysisError, match=r"time_s must be strictly increasing.*time_s\[3\]"):
        sampling_rate_from_times([0.0, 0.1, 0.2, 0.2, 0.3])


# --------------------------------------------------------------------------- bad inputs


def test_welch_bad_inputs() -> None:
    x = tone(1.0, 5.0, 10.0)
    with pytest.raises(AnalysisError, match=r"fs must be a finite sampling rate > 0 Hz, got fs=0"):
        welch_psd(x, 0.0)
    bad = x.copy()
    bad[7] = math.inf
    with pytest.raises(AnalysisError, match=r"signal has 1 non-finite samples \(first at index 7"):
        welch_psd(bad, FS)
    with pytest.raises(AnalysisError, match=r"signal must have at least 16 samples, got 10"):
        welch_psd(x[:10], FS)
    with pytest.raises(AnalysisError, match=r"signal must be 1-D .*shape \(2, 5000\)"):
        welch_psd(x.reshape(2, -1), FS)
    with pytest.raises(AnalysisError, match=r"nperseg must be an integer in \[16, 10000\].*20000"):
        welch_psd(x, FS, nperseg=20_000)
    with pytest.raises(AnalysisError, match=r"resolution_hz must be finite and > 0 Hz, got -1"):
        welch_psd(x, FS, resolution_hz=-1.0)
    with pytest.raises(AnalysisError, match=r"detrend must be 'constant', 'linear' or None"):
        welch_psd(x, FS, detrend="quadratic")  # type: ignore[arg-type]


def test_band_and_peak_bad_inputs() -> None:
    psd = welch_psd(tone(1.0, 5.0, 10.0), 80.0)  # Nyquist 40 Hz
    with pytest.raises(AnalysisError, match=r"f_high must be <= the Nyquist frequency 40 Hz.*50"):
        band_power(psd)
    with pytest.raises(AnalysisError, match=r"f_high must be > f_low, got f_low=20 Hz, f_high=10"):
        band_power(psd, 20.0, 10.0)
    with pytest.raises(AnalysisError, match=r"f_low must be >= 0 Hz, got f_low=-1"):
        band_power(psd, -1.0, 10.0)
    with pytest.raises(AnalysisError, match=r"count must be an integer >= 1, got count=0"):
        peak_frequencies(psd, count=0, f_high=40.0)
    with pytest.raises(AnalysisError, match=r"band \[1, 1.1\] Hz holds 1 PSD bins"):
        peak_frequencies(psd, f_low=1.0, f_high=1.1)
    with pytest.raises(AnalysisError, match=r"min_prominence_db must be finite and > 0 dB"):
        peak_frequencies(psd, f_high=40.0, min_prominence_db=0.0)


def test_total_power_is_parseval_exact_even_for_a_transient() -> None:
    from vib_twin.analysis.spectra import total_power

    fs = 1000.0
    t = np.arange(12000) / fs
    # one 2 Hz half-sine pulse early in the record: a bump crossing, not stationary noise
    x = np.where(t < 0.25, np.sin(2 * np.pi * 2.0 * t), 0.0) + 9.80665
    assert total_power(x, fs, 0.0, fs / 2) == pytest.approx(np.var(x), rel=1e-12)
    # Welch's tapered segments miss most of a pulse at the record's start
    welch = band_power(welch_psd(x, fs), 0.0, fs / 2)
    assert abs(welch / np.var(x) - 1.0) > 0.2
    # band split: a 10 Hz + 80 Hz record puts each sine's A^2/2 in its own band
    y = 2.0 * np.sin(2 * np.pi * 10.0 * t) + 0.5 * np.sin(2 * np.pi * 80.0 * t)
    assert total_power(y, fs, 0.0, 50.0) == pytest.approx(2.0, rel=1e-9)
    assert total_power(y, fs, 50.0, 500.0) == pytest.approx(0.125, rel=1e-9)
