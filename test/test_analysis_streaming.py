"""The block-by-block analysis (bounded memory, issue 6) equals the whole-record one.

The whole-record references are written out here with scipy and numpy, as the analysis
computed them before it streamed: one ``scipy.signal.welch`` over the record, one
``sosfilt`` over it and the metrics on the whole weighted history, one FFT for the band
power. Blocks deliberately smaller than the running-r.m.s. window and not multiples of it
exercise the state carried between blocks.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from conftest import EPS, sum_rounding

from vib_twin.analysis import iso2631, spectra
from vib_twin.analysis.cab_seat import sample_rate, signal_summary
from vib_twin.analysis.iso2631 import Weighting

FS = 1000.0


def _record(n: int, seed: int) -> np.ndarray:
    """A seat-like record: gravity, two modes, broadband noise and a bump transient."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    bump = 3.0 * np.exp(-(((t - 0.4 * t[-1]) / 0.05) ** 2)) * np.sin(2 * np.pi * 6.0 * t)
    modes = 0.4 * np.sin(2 * np.pi * 2.2 * t) + 0.1 * np.sin(2 * np.pi * 11.7 * t + 0.3)
    return 9.80665 + modes + bump + 0.05 * rng.standard_normal(n)


def _whole_record_metrics(x: np.ndarray, weighting: Weighting, at_rest: bool, settle: int):
    sos = iso2631.weighting_sos(weighting, FS)
    y = x - x.mean()
    zi = scipy.signal.sosfilt_zi(sos) * (y[0] if at_rest else 0.0)
    aw = scipy.signal.sosfilt(sos, y, zi=zi)[0][settle:]
    level = float(np.sqrt(np.mean(aw * aw)))
    return {
        "a_w": level,
        "mtvv": float(np.max(iso2631.running_rms(aw, FS))),
        "vdv": float((np.sum(aw**4) / FS) ** 0.25) * (x.size / aw.size) ** 0.25,
        "crest_factor": float(np.max(np.abs(aw))) / level,
    }


@pytest.mark.parametrize("block", [7, 999, 1000, 4096, 10**9])
def test_weighting_in_blocks_is_the_whole_record_filter_bit_for_bit(block: int) -> None:
    x = _record(9_000, seed=1)
    whole = iso2631.apply_weighting(x - x.mean(), FS, Weighting.WK, start_at_rest=True)
    parts = list(iso2631.weighted_blocks(x, FS, Weighting.WK, start_at_rest=True, block=block))
    assert len(parts) == -(-x.size // min(block, x.size))
    np.testing.assert_array_equal(np.concatenate(parts), whole)


@pytest.mark.parametrize(
    ("weighting", "at_rest", "block"),
    [(Weighting.WK, True, 337), (Weighting.WK, False, 2_500), (Weighting.WD, False, 65_536)],
)
def test_streamed_iso2631_metrics_equal_the_whole_record_ones(
    monkeypatch: pytest.MonkeyPatch, weighting: Weighting, at_rest: bool, block: int
) -> None:
    monkeypatch.setattr(iso2631, "BLOCK_SAMPLES", block)
    x = _record(30_000, seed=2)
    got = iso2631.whole_body_metrics(x, FS, weighting, start_at_rest=at_rest)
    want = _whole_record_metrics(x, weighting, at_rest, 0 if at_rest else round(4.0 * FS))
    # MTVV: the same cumulative sums in the same order; the others: the same terms summed
    # in blocks, against one sum (their x^4 as (x^2)^2 or x**4: 2 EPS apart per term), then
    # a root, a quotient and a product (EPS / 2 each)
    rounding = sum_rounding(x.size, partial_sums=-(-x.size // block) + 1) + 4 * EPS
    assert got.mtvv == want["mtvv"]
    for key in ("a_w", "vdv", "crest_factor"):
        assert getattr(got, key) == pytest.approx(want[key], rel=rounding, abs=0.0), key
    assert got.a8 == pytest.approx(got.a_w * 1.0, rel=EPS)  # k sqrt(T / 8) = 1: one product


@pytest.mark.parametrize("block_segments", [3, 10**6])
def test_welch_in_blocks_equals_scipy_over_the_whole_record(
    monkeypatch: pytest.MonkeyPatch, block_segments: int
) -> None:
    monkeypatch.setattr(spectra, "WELCH_BLOCK_SEGMENTS", block_segments)
    x = _record(6_011, seed=3)  # the last whole segment ends before the record does
    for nperseg, detrends in ((64, ("constant", "linear", None)), (501, ("constant",))):
        for detrend in detrends:
            got = spectra.welch_psd(x, FS, nperseg=nperseg, detrend=detrend)
            f, want = scipy.signal.welch(
                x, fs=FS, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                detrend=False if detrend is None else detrend, scaling="density",
            )  # fmt: skip
            np.testing.assert_array_equal(got.frequency_hz, f)
            if block_segments >= 10**6:  # one block: scipy's own result
                np.testing.assert_array_equal(got.psd, want)
            # scipy's own periodograms; their mean (a reduction across segments: not
            # pairwise) taken as blocks' means times their counts, summed, over the count
            segments = (x.size - nperseg) // (nperseg - nperseg // 2) + 1
            blocks = -(-segments // block_segments)
            rounding = sum_rounding(segments, partial_sums=blocks, pairwise=False) + 2 * EPS
            np.testing.assert_allclose(got.psd, want, rtol=rounding, atol=0.0)


@pytest.mark.parametrize("n", [4_000, 4_001])
def test_band_power_from_the_band_bins_equals_the_full_periodogram(n: int) -> None:
    x = _record(n, seed=4)
    spectrum = np.abs(np.fft.rfft(x - x.mean())) ** 2 / n**2
    spectrum[1:] *= 2.0
    if n % 2 == 0:
        spectrum[-1] /= 2.0
    f = np.fft.rfftfreq(n, 1.0 / FS)
    for lo, hi in ((0.0, 50.0), (2.0, 3.0), (0.1, 500.0), (100.3, 100.4), (0.0, 500.0)):
        want = float(spectrum[(f >= lo) & (f <= hi)].sum())
        assert spectra.total_power(x, FS, lo, hi) == want, (lo, hi)
    # Parseval: over the whole band the mean square about the mean
    assert spectra.total_power(x, FS, 0.0, 500.0) == pytest.approx(np.var(x), rel=1e-12)


def test_signal_summary_of_a_long_record_is_the_whole_record_analysis(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The numbers `vib-twin analyze` prints for one axis, over several Welch blocks (of 8
    segments here; 128 in use, i.e. records over 258 s at 1 kHz)."""
    monkeypatch.setattr(spectra, "WELCH_BLOCK_SEGMENTS", 8)
    x = _record(60_000, seed=5)
    got = signal_summary(x, FS)
    f, psd = scipy.signal.welch(x, fs=FS, window="hann", nperseg=4000, noverlap=2000)
    band = f <= 50.0
    np.testing.assert_array_equal(got["psd_0_50hz"]["frequency_hz"], f[band])
    segments = (x.size - 4000) // 2000 + 1
    blocks = -(-segments // 8)  # (as in the Welch test above)
    rounding = sum_rounding(segments, partial_sums=blocks, pairwise=False) + 2 * EPS
    np.testing.assert_allclose(got["psd_0_50hz"]["psd"], psd[band], rtol=rounding, atol=0.0)
    assert got["rms"] == float(np.sqrt(np.mean((x - x.mean()) ** 2)))
    assert got["peak_frequencies_hz"][0] == pytest.approx(2.2, abs=0.02)
    assert sample_rate(np.arange(x.size, dtype=np.int64) * 1_000_000, "/seat/imu") == FS
