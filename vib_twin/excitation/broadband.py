"""Broadband random base acceleration at the mounts.

The paper drove its model with accelerations measured at the mount bases, which carry
engine, drivetrain and tyre-lug vibration up to and beyond 50 Hz. A road seen through a
tractor body on tyres has almost nothing above ~10 Hz, so the cab mount modes (17-36 Hz)
are barely excited and the design trends of Figs. 5-8 cannot appear. This excitation
stands in for the measured records: each mount base gets an independent band-limited
acceleration with a flat PSD (sum of harmonics with random phases, so the realised PSD is
exactly the target), integrated analytically per harmonic: no drift, no filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vib_twin.excitation.errors import ExcitationError
from vib_twin.excitation.tractor import BaseMotion


@dataclass(frozen=True)
class BroadbandBaseAcceleration:
    """Flat acceleration PSD ``psd`` ((m/s^2)^2/Hz) between ``f_low`` and ``f_high`` (Hz)."""

    psd: float
    f_low: float
    f_high: float
    seed: int = 0

    def __post_init__(self) -> None:
        if not np.isfinite(self.psd) or self.psd <= 0.0:
            raise ExcitationError(f"broadband psd = {self.psd!r} (m/s^2)^2/Hz; must be > 0")
        if not (0.0 < self.f_low < self.f_high):
            raise ExcitationError(
                f"broadband band f_low = {self.f_low!r} Hz, f_high = {self.f_high!r} Hz; "
                "need 0 < f_low < f_high"
            )

    def mount_base_motion(self, mounts: int, duration: float, dt: float) -> BaseMotion:
        if self.f_high >= 0.5 / dt:
            raise ExcitationError(
                f"broadband f_high = {self.f_high:g} Hz must be below the Nyquist frequency "
                f"{0.5 / dt:g} Hz of rate_hz"
            )
        steps = int(round(duration / dt))
        n = steps + 1
        time = np.arange(n, dtype=np.float64) * dt
        df = 1.0 / (steps * dt)  # harmonics on the record's own frequency grid
        k = np.arange(np.ceil(self.f_low / df), np.floor(self.f_high / df) + 1).astype(np.int64)
        amplitude = np.sqrt(2.0 * self.psd * df)
        omega = 2 * np.pi * k * df
        rng = np.random.default_rng(self.seed)
        phases = rng.uniform(0.0, 2 * np.pi, size=(mounts, k.size))
        displacement = np.empty((n, mounts))
        velocity = np.empty((n, mounts))
        # a = A cos(wt + p)  ->  v = A/w sin(wt + p),  q = -A/w^2 cos(wt + p). On this grid
        # w t_j = 2 pi k j / steps, so each sum of harmonics is one inverse real FFT over
        # the record (exact, O(n log n)), periodic: the last sample repeats the first.
        for i in range(mounts):
            rotation = np.exp(1j * phases[i]) * (steps / 2.0)
            spectrum = np.zeros(steps // 2 + 1, dtype=np.complex128)
            spectrum[k] = rotation * (-amplitude / omega**2)
            displacement[:steps, i] = np.fft.irfft(spectrum, steps)
            spectrum[k] = rotation * (-1j * amplitude / omega)
            velocity[:steps, i] = np.fft.irfft(spectrum, steps)
        displacement[steps], velocity[steps] = displacement[0], velocity[0]
        # start at rest on the base's initial position: the mean offset is irrelevant
        return BaseMotion(time=time, displacement=displacement, velocity=velocity)
