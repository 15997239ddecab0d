"""Road height profiles h(s) of the left and right wheel tracks.

``s`` is the distance travelled along the road (m), ``h`` the road height (m) and
``dh/ds`` its slope (m/m). A :class:`RoadProfile` is one wheel track; a road
(:class:`HalfSineBumps`, :class:`FlatRoad`, :class:`Iso8608Road`) gives the pair of
tracks through ``tracks() -> (left, right)``. Turning tracks into mount motion is the
job of :mod:`vib_twin.excitation.tractor`; this module is geometry only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from vib_twin.excitation.checks import check_real
from vib_twin.excitation.errors import ExcitationError

FloatArray = NDArray[np.float64]

#: ISO 8608:2016 reference spatial frequency n0 (cycles/m).
ISO8608_N0 = 0.1
#: ISO 8608 waviness: exponent of the displacement PSD G_d(n) = G_d(n0) (n/n0)^-w.
ISO8608_WAVINESS = 2.0
#: ISO 8608:2016 Table: geometric mean of G_d(n0) per class (m^3 = m^2 / (cycles/m)).
#: Each class spans a factor 4 (x2 per class in rms), A = 16e-6 ... H = 262144e-6.
ISO8608_GD_N0: Mapping[str, float] = MappingProxyType(
    {
        "A": 16e-6,
        "B": 64e-6,
        "C": 256e-6,
        "D": 1024e-6,
        "E": 4096e-6,
        "F": 16384e-6,
        "G": 65536e-6,
        "H": 262144e-6,
    }
)

# Fewest samples per shortest wavelength 1/n_max for the cubic spline between samples.
# Spline error at that wavelength: 2 % in height and 4.5 % in slope at 4 samples,
# 0.2 % and 0.7 % at the default 7 (dx = 0.05 m); longer wavelengths do far better.
_MIN_SAMPLES_PER_WAVELENGTH = 4.0


@runtime_checkable
class RoadProfile(Protocol):
    """Height of one wheel track along the travelled distance."""

    @property
    def length(self) -> float:
        """Distance (m) over which the profile is defined."""
        ...

    # s is NDArray[Any] so callers may pass any real array (e.g. speed * time, typed
    # floating[Any]) and implementations may still declare float64 parameters.
    def height(self, s: NDArray[Any]) -> FloatArray:
        """Road height h(s) (m) at distances ``s`` (m); same shape as ``s``."""
        ...

    def slope(self, s: NDArray[Any]) -> FloatArray:
        """Road slope dh/ds (m/m) at distances ``s`` (m); same shape as ``s``."""
        ...


def _check_int(owner: str, name: str, value: object, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ExcitationError(
            f"{owner}.{name} = {value!r} is invalid; it must be an integer >= {minimum}"
        )


def _as_distance(owner: str, s: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(s, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ExcitationError(
            f"{owner}: distance s must be finite (m); got {float(arr[idx])!r} at index {idx}"
        )
    return arr


# --------------------------------------------------------------------------- bumps


@dataclass(frozen=True)
class HalfSineBumps:
    """A row of equal half-sine bumps laid across the road (the paper's test road).

    The paper's bumps are 8.6 cm high and 2.00 m long and "installed at 2.75 m
    intervals". We read 2.75 m as the clear ``gap`` of flat road between the end of one
    bump and the start of the next (pitch = length + gap = 4.75 m), not as the
    centre-to-centre pitch, which would leave only 0.75 m of flat between 2 m bumps.

    This class is plain geometry; its ``height``/``length`` are the bump's, so the
    wheel-track profile is :meth:`track` (a :class:`BumpTrack`).
    """

    height: float = 0.086  # m, crest height
    length: float = 2.00  # m, along the travel direction
    gap: float = 2.75  # m, flat road between consecutive bumps (see class docstring)
    count: int = 3
    start: float = 0.0  # m, leading edge of the first bump from s = 0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_real(owner, "height", self.height, "m", minimum=0.0)
        check_real(owner, "length", self.length, "m", minimum=0.0)
        # A zero gap (bumps back to back) is still a well-defined road.
        check_real(owner, "gap", self.gap, "m", minimum=0.0, strict=False)
        check_real(owner, "start", self.start, "m", minimum=0.0, strict=False)
        _check_int(owner, "count", self.count, 1)

    @property
    def pitch(self) -> float:
        """Distance (m) from one bump's leading edge to the next one's."""
        return float(self.length + self.gap)

    @property
    def bump_starts(self) -> FloatArray:
        """Leading-edge distances s_j (m) of the bumps, j = 0..count-1."""
        starts: FloatArray = self.start + self.pitch * np.arange(self.count, dtype=np.float64)
        return starts

    @property
    def end(self) -> float:
        """Distance (m) of the trailing edge of the last bump."""
        return float(self.start + self.count * self.length + (self.count - 1) * self.gap)

    def track(self) -> BumpTrack:
        """The wheel-track profile over these bumps."""
        return BumpTrack(self)

    def tracks(
        self, sides: Literal["both", "left", "right"] = "both"
    ) -> tuple[RoadProfile, RoadProfile]:
        """``(left, right)`` tracks; ``sides`` says which wheels meet the bumps.

        The other track is a :class:`FlatRoad` of the same length (paper Fig. 2b: left
        wheels over the bumps, right wheels on the flat).
        """
        bumps = self.track()
        flat = FlatRoad(length=bumps.length)
        if sides == "both":
            return bumps, bumps
        if sides == "left":
            return bumps, flat
        if sides == "right":
            return flat, bumps
        raise ExcitationError(
            f"HalfSineBumps.tracks: sides = {sides!r} is invalid; "
            "it must be 'both', 'left' or 'right'"
        )


@dataclass(frozen=True)
class BumpTrack:
    """Wheel-track profile of :class:`HalfSineBumps`: h = H sin(pi (s - s_j) / L) on bump j.

    Defined over ``[0, end of last bump]``; the height is zero before, between and after
    the bumps (including s < 0, where a rear axle starts).
    """

    bumps: HalfSineBumps

    @property
    def length(self) -> float:
        return self.bumps.end

    def _locate(self, s: npt.ArrayLike) -> tuple[FloatArray, NDArray[np.intp]]:
        b = self.bumps
        rel = _as_distance(type(self).__name__, s) - b.start
        j = np.floor(rel / b.pitch).astype(np.intp)
        u: FloatArray = rel - j * b.pitch  # distance past bump j's leading edge
        return u, j

    def height(self, s: npt.ArrayLike) -> FloatArray:
        b = self.bumps
        u, j = self._locate(s)
        on = (j >= 0) & (j < b.count) & (u <= b.length)
        h: FloatArray = np.where(on, b.height * np.sin(np.pi * u / b.length), 0.0)
        return h

    def slope(self, s: npt.ArrayLike) -> FloatArray:
        b = self.bumps
        u, j = self._locate(s)
        # Half-open [s_j, s_j + L): at the kinks the slope is the one on the bump's
        # side going forward, so a wheel meets the rising slope at the leading edge.
        on = (j >= 0) & (j < b.count) & (u < b.length)
        k = np.pi / b.length
        ds: FloatArray = np.where(on, b.height * k * np.cos(k * u), 0.0)
        return ds


# ---------------------------------------------------------------------------- flat


@dataclass(frozen=True)
class FlatRoad:
    """Zero height everywhere; ``length`` (m) is only the nominal distance of a run.

    The default ``inf`` says the road has no end; give a finite length when it stands
    for a scenario's distance (e.g. the flat side of a one-sided bump run).
    """

    length: float = math.inf

    def __post_init__(self) -> None:
        check_real(type(self).__name__, "length", self.length, "m", minimum=0.0, allow_inf=True)

    def height(self, s: npt.ArrayLike) -> FloatArray:
        return np.zeros_like(_as_distance(type(self).__name__, s))

    def slope(self, s: npt.ArrayLike) -> FloatArray:
        return np.zeros_like(_as_distance(type(self).__name__, s))

    def tracks(self) -> tuple[RoadProfile, RoadProfile]:
        return self, self


# ------------------------------------------------------------------ sampled profile


@dataclass(frozen=True, eq=False)
class PeriodicProfile:
    """Profile sampled at s = k * step (k = 0..N-1) that repeats with period N * step.

    Between samples the height is a periodic cubic spline and the slope is that
    spline's exact derivative, so ``slope`` is consistent with ``height`` and both are
    continuous. Linear interpolation would make the slope (hence the mount velocity
    v * dh/ds) jump at every sample, injecting spurious content at v / step Hz.
    Outside ``[0, length)`` the profile repeats: continuous, unlike a drop to zero.
    """

    step: float  # m
    samples: FloatArray  # m, heights at s = k * step
    _spline: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_real(owner, "step", self.step, "m", minimum=0.0)
        y = np.array(self.samples, dtype=np.float64)  # private copy: callers may mutate
        if y.ndim != 1 or y.size < 4:
            raise ExcitationError(
                f"{owner}.samples has shape {y.shape}; it must be 1-D with at least 4 samples"
            )
        bad = np.flatnonzero(~np.isfinite(y))
        if bad.size:
            raise ExcitationError(
                f"{owner}.samples[{bad[0]}] = {float(y[bad[0]])!r} m is invalid; "
                "heights must be finite"
            )
        y.flags.writeable = False
        knots = self.step * np.arange(y.size + 1, dtype=np.float64)
        # imported here, not for every twin's start-up (vib-twin modes needs no road)
        from scipy.interpolate import CubicSpline  # type: ignore[import-untyped, unused-ignore]

        spline = CubicSpline(knots, np.append(y, y[0]), bc_type="periodic")
        object.__setattr__(self, "samples", y)
        object.__setattr__(self, "_spline", spline)

    @property
    def length(self) -> float:
        return float(self.step * self.samples.size)

    def height(self, s: npt.ArrayLike) -> FloatArray:
        s_arr = np.mod(_as_distance(type(self).__name__, s), self.length)
        return np.asarray(self._spline(s_arr), dtype=np.float64)

    def slope(self, s: npt.ArrayLike) -> FloatArray:
        s_arr = np.mod(_as_distance(type(self).__name__, s), self.length)
        return np.asarray(self._spline(s_arr, 1), dtype=np.float64)


# ------------------------------------------------------------------------ ISO 8608


@dataclass(frozen=True)
class Iso8608Road:
    """ISO 8608:2016 random road of class 'A'..'H', left and right tracks independent.

    Displacement PSD (one-sided, spatial): G_d(n) = G_d(n0) (n / n0)^-2 for
    n_min <= n <= n_max, n0 = 0.1 cycles/m, G_d(n0) from :data:`ISO8608_GD_N0`.

    Generation (sum of harmonics, random phase): on the grid n_k = k / length inside
    [n_min, n_max], h(s) = sum_k sqrt(2 G_d(n_k) dn) cos(2 pi n_k s + phi_k), dn =
    1 / length, phi_k uniform on [0, 2 pi). The grid being the profile's own Fourier
    grid makes the realised periodogram equal G_d(n_k) exactly (only the phases are
    random) and makes the profile periodic over ``length``; it is evaluated with one
    inverse FFT on a step of ``length / ceil(length / dx)`` <= dx and interpolated by
    a periodic cubic spline (:class:`PeriodicProfile`). Wavelengths longer than
    ``length`` cannot be represented, so roads shorter than 1 / n_min (91 m) lack the
    longest ISO wavelengths.

    The left and right tracks use phases from the two children of
    ``SeedSequence(seed).spawn(2)``: independent, and identical for the same seed.
    ``height``/``slope`` of the road itself are those of the left track. Beyond
    ``[0, length)`` (also s < 0) the profile repeats.
    """

    road_class: str
    length: float  # m
    seed: int = 0
    n_min: float = 0.011  # cycles/m (ISO 8608 band)
    n_max: float = 2.83  # cycles/m
    dx: float = 0.05  # m, largest sample step

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if not isinstance(self.road_class, str) or self.road_class not in ISO8608_GD_N0:
            raise ExcitationError(
                f"{owner}.road_class = {self.road_class!r} is invalid; "
                f"valid ISO 8608 classes are {', '.join(ISO8608_GD_N0)}"
            )
        check_real(owner, "length", self.length, "m", minimum=0.0)
        _check_int(owner, "seed", self.seed, 0)
        check_real(owner, "n_min", self.n_min, "cycles/m", minimum=0.0)
        check_real(owner, "n_max", self.n_max, "cycles/m", minimum=self.n_min)
        check_real(owner, "dx", self.dx, "m", minimum=0.0)
        if self.n_max * self.dx > 1.0 / _MIN_SAMPLES_PER_WAVELENGTH:
            raise ExcitationError(
                f"{owner}.dx = {self.dx!r} m is too coarse for n_max = {self.n_max!r} "
                f"cycles/m; it must be <= 1 / ({_MIN_SAMPLES_PER_WAVELENGTH:g} n_max) = "
                f"{1.0 / (_MIN_SAMPLES_PER_WAVELENGTH * self.n_max):.6g} m"
            )
        k = self._harmonic_indices()
        if k.size == 0:
            raise ExcitationError(
                f"{owner}.length = {self.length!r} m holds no harmonic k / length inside "
                f"n_min..n_max = {self.n_min!r}..{self.n_max!r} cycles/m; it must be at "
                f"least 1 / n_max = {1.0 / self.n_max:.6g} m"
            )

    # -- spectrum -------------------------------------------------------------

    def psd(self, n: npt.ArrayLike) -> FloatArray:
        """Target one-sided displacement PSD G_d(n) (m^3) at spatial frequencies n
        (cycles/m); zero outside [n_min, n_max], as realised by the generator."""
        n_arr = np.asarray(n, dtype=np.float64)
        inside = (n_arr >= self.n_min) & (n_arr <= self.n_max)
        safe = np.where(inside, n_arr, ISO8608_N0)  # avoid 0 ** -2 outside the band
        gd_n0 = ISO8608_GD_N0[self.road_class]
        g: FloatArray = np.where(inside, gd_n0 * (safe / ISO8608_N0) ** -ISO8608_WAVINESS, 0.0)
        return g

    @property
    def n_samples(self) -> int:
        """Samples per track over one period ``length``."""
        return max(4, math.ceil(self.length / self.dx - 1e-9))

    @property
    def step(self) -> float:
        """Actual sample step (m): ``length / n_samples`` <= dx."""
        return float(self.length / self.n_samples)

    def _harmonic_indices(self) -> NDArray[np.intp]:
        # Tolerances so band edges that are exact multiples of 1/length are included.
        k_lo = max(1, math.ceil(self.n_min * self.length - 1e-9))
        k_hi = math.floor(self.n_max * self.length + 1e-9)
        return np.arange(k_lo, k_hi + 1, dtype=np.intp)

    def harmonic_amplitudes(self) -> tuple[FloatArray, FloatArray]:
        """``(n_k, a_k)``: harmonic spatial frequencies (cycles/m) and amplitudes (m)."""
        n_k: FloatArray = self._harmonic_indices() / self.length
        dn = 1.0 / self.length
        a_k: FloatArray = np.sqrt(2.0 * self.psd(n_k) * dn)
        return n_k, a_k

    @property
    def target_rms(self) -> float:
        """R.m.s. height (m) of each track over one period: sqrt(sum G_d(n_k) dn)."""
        _, a_k = self.harmonic_amplitudes()
        return float(np.sqrt(0.5 * np.sum(a_k**2)))

    # -- realisation ----------------------------------------------------------

    def _realise(self, seq: np.random.SeedSequence) -> PeriodicProfile:
        n = self.n_samples
        k = self._harmonic_indices()
        _, a_k = self.harmonic_amplitudes()
        phase = np.random.default_rng(seq).uniform(0.0, 2.0 * np.pi, size=k.size)
        # irfft(X)[j] = (1/n) sum over +-k of X_k e^{2 pi i k j / n}, so X_k = (n/2) a_k e^{i phi}
        # gives a_k cos(2 pi k j / n + phi_k); k < n/2 is ensured by the dx check.
        spectrum = np.zeros(n // 2 + 1, dtype=np.complex128)
        spectrum[k] = 0.5 * n * a_k * np.exp(1j * phase)
        samples = np.fft.irfft(spectrum, n=n)
        return PeriodicProfile(step=self.step, samples=samples)

    @cached_property
    def _tracks(self) -> tuple[PeriodicProfile, PeriodicProfile]:
        left_seq, right_seq = np.random.SeedSequence(self.seed).spawn(2)
        return self._realise(left_seq), self._realise(right_seq)

    def tracks(self) -> tuple[RoadProfile, RoadProfile]:
        """``(left, right)`` independent realisations (computed once, then cached)."""
        return self._tracks

    def height(self, s: npt.ArrayLike) -> FloatArray:
        """Left-track height (m)."""
        return self._tracks[0].height(s)

    def slope(self, s: npt.ArrayLike) -> FloatArray:
        """Left-track slope (m/m)."""
        return self._tracks[0].slope(s)
