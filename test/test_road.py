"""Tests of vib_twin.excitation.road: half-sine bumps, flat road, ISO 8608 roads."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal  # type: ignore[import-untyped, unused-ignore]

from vib_twin.excitation.errors import ExcitationError
from vib_twin.excitation.road import (
    ISO8608_GD_N0,
    BumpTrack,
    FlatRoad,
    HalfSineBumps,
    Iso8608Road,
    PeriodicProfile,
    RoadProfile,
)

PAPER = HalfSineBumps(height=0.086, length=2.0, gap=2.75, count=3, start=3.0)


# ---------------------------------------------------------------------------- bumps


def test_bump_peaks_at_centres() -> None:
    track = PAPER.track()
    centres = PAPER.bump_starts + PAPER.length / 2
    np.testing.assert_allclose(track.height(centres), PAPER.height, rtol=1e-12)
    np.testing.assert_allclose(track.slope(centres), 0.0, atol=1e-12)


def test_three_bumps_spaced_by_length_plus_gap() -> None:
    np.testing.assert_allclose(PAPER.bump_starts, [3.0, 7.75, 12.5])
    assert PAPER.pitch == pytest.approx(4.75)
    assert PAPER.end == pytest.approx(14.5)
    track = PAPER.track()
    assert track.length == pytest.approx(14.5)
    s = np.arange(-5.0, 25.0, 0.001)
    h = track.height(s)
    peaks, _ = signal.find_peaks(h)
    np.testing.assert_allclose(s[peaks], [4.0, 8.75, 13.5], atol=1e-9)
    # Bumps occupy exactly [s_j, s_j + L]: 3 x 2 m of the sampled distance is positive.
    assert np.count_nonzero(h > 0) * 0.001 == pytest.approx(6.0, abs=0.01)


def test_zero_before_between_and_after_bumps() -> None:
    track = PAPER.track()
    flat = np.array([-2.0, 0.0, 2.99, 5.01, 6.0, 7.7, 9.8, 11.0, 12.45, 14.6, 100.0])
    np.testing.assert_array_equal(track.height(flat), 0.0)
    np.testing.assert_array_equal(track.slope(flat), 0.0)


def test_bump_shape_is_half_sine() -> None:
    track = PAPER.track()
    u = np.linspace(0.0, PAPER.length, 41)
    expected = PAPER.height * np.sin(np.pi * u / PAPER.length)
    for s_j in PAPER.bump_starts:
        np.testing.assert_allclose(track.height(s_j + u), expected, atol=1e-12)


def test_bump_slope_matches_numerical_derivative() -> None:
    track = PAPER.track()
    s = np.linspace(-1.0, 16.0, 3401)
    eps = 1e-6
    numeric = (track.height(s + eps) - track.height(s - eps)) / (2 * eps)
    smooth = np.ones_like(s, dtype=bool)
    for s_j in PAPER.bump_starts:  # the slope is discontinuous at the bump edges
        for edge in (s_j, s_j + PAPER.length):
            smooth &= np.abs(s - edge) > 2 * eps
    np.testing.assert_allclose(track.slope(s)[smooth], numeric[smooth], atol=1e-7)
    # Analytic value at the leading edge: H * pi / L.
    assert float(track.slope(np.array(3.0))) == pytest.approx(0.086 * math.pi / 2.0)


def test_bump_accepts_scalars_and_keeps_shape() -> None:
    track = PAPER.track()
    assert track.height(np.array(4.0)).shape == ()
    assert track.height(np.zeros((2, 3))).shape == (2, 3)
    assert isinstance(track, RoadProfile)


def test_bump_tracks_by_side() -> None:
    left, right = PAPER.tracks()
    assert isinstance(left, BumpTrack) and left is right
    left, right = PAPER.tracks("left")
    assert isinstance(left, BumpTrack) and isinstance(right, FlatRoad)
    assert right.length == pytest.approx(left.length)
    left, right = PAPER.tracks("right")
    assert isinstance(left, FlatRoad) and isinstance(right, BumpTrack)
    with pytest.raises(ExcitationError, match="sides = 'middle'.*'both', 'left' or 'right'"):
        PAPER.tracks("middle")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"height": -0.1}, r"HalfSineBumps.height = -0.1 m is invalid; .*> 0 m"),
        ({"height": 0.0}, r"HalfSineBumps.height = 0.0 m"),
        ({"length": math.nan}, r"HalfSineBumps.length = nan m is invalid"),
        ({"gap": -1.0}, r"HalfSineBumps.gap = -1.0 m is invalid; .*>= 0 m"),
        ({"start": -0.5}, r"HalfSineBumps.start = -0.5 m is invalid; .*>= 0 m"),
        ({"count": 0}, r"HalfSineBumps.count = 0 is invalid; .*integer >= 1"),
        ({"count": 2.5}, r"HalfSineBumps.count = 2.5 is invalid"),
        ({"count": True}, r"HalfSineBumps.count = True is invalid"),
        ({"height": "0.086"}, r"HalfSineBumps.height = '0.086' is invalid"),
    ],
)
def test_bump_validation(kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ExcitationError, match=pattern):
        HalfSineBumps(**kwargs)  # type: ignore[arg-type]


def test_non_finite_distance_is_rejected() -> None:
    with pytest.raises(ExcitationError, match=r"BumpTrack: distance s must be finite.*nan.*\(1,\)"):
        PAPER.track().height(np.array([0.0, math.nan]))


# ----------------------------------------------------------------------------- flat


def test_flat_road_is_zero() -> None:
    road = FlatRoad(length=40.0)
    s = np.linspace(-10, 50, 7)
    np.testing.assert_array_equal(road.height(s), 0.0)
    np.testing.assert_array_equal(road.slope(s), 0.0)
    assert road.tracks() == (road, road)
    assert FlatRoad().length == math.inf
    with pytest.raises(ExcitationError, match=r"FlatRoad.length = -1.0 m is invalid"):
        FlatRoad(length=-1.0)


# ------------------------------------------------------------------------- ISO 8608


def _band_ratios(road: Iso8608Road, length: float) -> list[float]:
    """Welch PSD / target PSD averaged over bands in 0.05-1 cycles/m, left track."""
    left, _ = road.tracks()
    dx = 0.05
    # Off the knots, so the spline interpolation is part of what is measured.
    s = 0.013 + dx * np.arange(int(length / dx), dtype=np.float64)
    n, psd = signal.welch(left.height(s), fs=1.0 / dx, nperseg=4096)
    edges = [0.05, 0.1, 0.2, 0.5, 1.0]
    ratios = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (n >= lo) & (n < hi)
        ratios.append(float(np.mean(psd[band]) / np.mean(road.psd(n[band]))))
    return ratios


@pytest.mark.parametrize("road_class", ["A", "C"])
def test_iso_psd_matches_target(road_class: str) -> None:
    ratios = _band_ratios(Iso8608Road(road_class, length=10_000.0, seed=3), 10_000.0)
    print(f"class {road_class}: Welch / target per band {[round(r, 3) for r in ratios]}")
    assert all(0.8 <= r <= 1.2 for r in ratios), ratios


def test_iso_class_table_and_psd_at_n0() -> None:
    assert dict(ISO8608_GD_N0) == {
        "A": 16e-6,
        "B": 64e-6,
        "C": 256e-6,
        "D": 1024e-6,
        "E": 4096e-6,
        "F": 16384e-6,
        "G": 65536e-6,
        "H": 262144e-6,
    }
    road = Iso8608Road("C", length=100.0)
    assert float(road.psd(0.1)) == pytest.approx(256e-6)
    assert float(road.psd(0.2)) == pytest.approx(64e-6)  # w = 2: x2 in n, /4 in G
    assert float(road.psd(0.005)) == 0.0 and float(road.psd(3.0)) == 0.0


def test_iso_rms_ratio_c_to_a_is_four() -> None:
    length = 2000.0
    s = Iso8608Road("A", length).step * np.arange(Iso8608Road("A", length).n_samples)
    rms_a = np.std(Iso8608Road("A", length, seed=1).height(s))
    rms_c = np.std(Iso8608Road("C", length, seed=2).height(s))
    assert rms_c / rms_a == pytest.approx(4.0, rel=1e-9)
    # Deterministic amplitudes: the realised r.m.s. over one period is the target.
    assert rms_a == pytest.approx(Iso8608Road("A", length).target_rms, rel=1e-9)


def test_iso_same_seed_same_profile() -> None:
    s = np.linspace(0, 300, 5001)
    a, b = Iso8608Road("B", 300.0, seed=11), Iso8608Road("B", 300.0, seed=11)
    for ta, tb in zip(a.tracks(), b.tracks(), strict=True):
        np.testing.assert_array_equal(ta.height(s), tb.height(s))
    other = Iso8608Road("B", 300.0, seed=12)
    assert not np.allclose(other.height(s), a.height(s))
    np.testing.assert_array_equal(a.height(s), a.tracks()[0].height(s))


def test_iso_tracks_independent() -> None:
    road = Iso8608Road("C", 10_000.0, seed=5)
    left, right = road.tracks()
    s = 0.05 * np.arange(200_000, dtype=np.float64)
    r_h = np.corrcoef(left.height(s), right.height(s))[0, 1]
    r_slope = np.corrcoef(left.slope(s), right.slope(s))[0, 1]
    print(f"left/right correlation: height {r_h:.3f}, slope {r_slope:.3f}")
    assert abs(r_h) < 0.15  # low-n harmonics dominate the height: few degrees of freedom
    assert abs(r_slope) < 0.05


def test_iso_slope_is_derivative_of_height() -> None:
    left, _ = Iso8608Road("D", 200.0, seed=2).tracks()
    s = np.linspace(0.0, 200.0, 20_001)
    eps = 1e-5
    numeric = (left.height(s + eps) - left.height(s - eps)) / (2 * eps)
    slope = left.slope(s)
    assert np.max(np.abs(slope - numeric)) < 1e-5 * np.max(np.abs(slope))


def test_iso_profile_is_periodic_and_smooth() -> None:
    road = Iso8608Road("C", 40.0, seed=7)
    s = np.linspace(-3.0, 3.0, 101)
    np.testing.assert_allclose(road.height(s + road.length), road.height(s), atol=1e-12)
    np.testing.assert_allclose(road.slope(s + road.length), road.slope(s), atol=1e-10)
    assert road.step <= road.dx and road.step * road.n_samples == pytest.approx(40.0)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (
            {"road_class": "Z"},
            r"road_class = 'Z' is invalid; valid ISO 8608 classes are "
            r"A, B, C, D, E, F, G, H",
        ),
        ({"road_class": "c"}, r"road_class = 'c' is invalid"),
        ({"length": 0.0}, r"Iso8608Road.length = 0.0 m is invalid"),
        ({"length": 0.2}, r"length = 0.2 m holds no harmonic"),
        ({"seed": -1}, r"Iso8608Road.seed = -1 is invalid; it must be an integer >= 0"),
        ({"n_min": 0.0}, r"Iso8608Road.n_min = 0.0 cycles/m is invalid"),
        ({"n_max": 0.01}, r"Iso8608Road.n_max = 0.01 cycles/m is invalid; .*> 0.011"),
        ({"dx": 0.2}, r"Iso8608Road.dx = 0.2 m is too coarse for n_max = 2.83"),
    ],
)
def test_iso_validation(kwargs: dict[str, object], pattern: str) -> None:
    args: dict[str, object] = {"road_class": "A", "length": 100.0}
    args.update(kwargs)
    with pytest.raises(ExcitationError, match=pattern):
        Iso8608Road(**args)  # type: ignore[arg-type]


def test_periodic_profile_validation() -> None:
    with pytest.raises(ExcitationError, match=r"samples has shape \(3,\).*at least 4"):
        PeriodicProfile(step=0.1, samples=np.zeros(3))
    with pytest.raises(ExcitationError, match=r"samples\[2\] = nan m is invalid"):
        PeriodicProfile(step=0.1, samples=np.array([0.0, 1.0, math.nan, 0.0]))
    with pytest.raises(ExcitationError, match=r"PeriodicProfile.step = 0 m is invalid"):
        PeriodicProfile(step=0, samples=np.zeros(8))


@pytest.mark.parametrize(("duration", "dt"), [(2.0, 1e-3), (1.37, 1 / 400)])
def test_broadband_base_motion_is_the_sum_of_its_harmonics(duration: float, dt: float) -> None:
    """The inverse FFT equals the harmonic sum written out (a = A cos(wt + p), v = A/w
    sin(wt + p), q = -A/w^2 cos(wt + p) on the record's grid k / (steps dt)), to the sum's
    rounding; and the acceleration's periodogram is the flat PSD on every harmonic."""
    from vib_twin.excitation.broadband import BroadbandBaseAcceleration

    psd, f_low, f_high, seed = 0.0051, 1.0, 50.0, 7
    motion = BroadbandBaseAcceleration(psd, f_low, f_high, seed).mount_base_motion(2, duration, dt)
    steps = round(duration / dt)
    df = 1.0 / (steps * dt)
    k = np.arange(np.ceil(f_low / df), np.floor(f_high / df) + 1)
    omega, amplitude = 2 * np.pi * k * df, np.sqrt(2 * psd * df)
    phases = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, size=(2, k.size))
    t = np.arange(steps + 1) * dt
    for i in range(2):
        arg = np.outer(t, omega) + phases[i]
        q = np.cos(arg) @ (-amplitude / omega**2)
        v = np.sin(arg) @ (amplitude / omega)
        for got, want in ((motion.displacement[:, i], q), (motion.velocity[:, i], v)):
            # each route rounds about k.size terms of its largest magnitude
            bound = 8 * k.size * np.finfo(float).eps * np.max(np.abs(want))
            assert np.max(np.abs(got - want)) <= bound
        # the acceleration i w V_k of the periodic velocity: A / 2 on every harmonic (the
        # flat PSD, sqrt(2 psd df) each), nothing elsewhere
        spectrum = np.abs(np.fft.rfft(motion.velocity[:steps, i])) / steps
        on = k.astype(int)
        np.testing.assert_allclose(spectrum[on] * omega, amplitude / 2, rtol=1e-9)
        assert np.max(np.delete(spectrum, on)) <= 1e-9 * np.max(spectrum)
