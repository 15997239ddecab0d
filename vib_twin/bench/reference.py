"""The reference loop: how fast this machine runs a plain Python time-stepping loop.

The offline figures are simulated seconds per wall second of compiled integrators; their
absolute targets are requirements of use (how much faster than real time a twin must run),
so a slower machine misses them with the same code. Beside each, as its ``baseline``, the
same unit from a fixed loop that any machine runs alike: classical RK4 of one damped
oscillator (x'' + 2 zeta w x' + w^2 x = 0) in pure Python floats, one step per sample at
the figure's own sample rate. Its speed is the machine's single-core interpreter speed; the
ratio (ours / reference) is what the twin's code gains over a textbook loop on the same
core, and stays put from one machine to the next when the code does.
"""

from __future__ import annotations

import time

REFERENCE_STEPS = 20_000  # ~15 ms a pass on a 2020s core: long enough for perf_counter
REFERENCE_REPEATS = 5  # best of: a pass interrupted by another process is discarded
OMEGA = 2.0 * 3.141592653589793 * 5.0  # rad/s: 5 Hz, well resolved at 1 kHz and up
ZETA = 0.05


def _rk4_oscillator(steps: int, h: float) -> float:
    """``steps`` RK4 steps of the damped oscillator from x = 1; the final x (kept, so no
    step can be skipped)."""
    c, k = 2.0 * ZETA * OMEGA, OMEGA * OMEGA
    x, v = 1.0, 0.0
    half = 0.5 * h
    for _ in range(steps):
        a1 = -c * v - k * x
        x2, v2 = x + half * v, v + half * a1
        a2 = -c * v2 - k * x2
        x3, v3 = x + half * v2, v + half * a2
        a3 = -c * v3 - k * x3
        x4, v4 = x + h * v3, v + h * a3
        a4 = -c * v4 - k * x4
        x += h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return x


def reference_speed(rate_hz: float) -> float:
    """Simulated seconds per wall second of the reference loop at ``rate_hz`` (best of
    ``REFERENCE_REPEATS`` passes of ``REFERENCE_STEPS`` steps)."""
    best = float("inf")
    for _ in range(REFERENCE_REPEATS):
        start = time.perf_counter()
        _rk4_oscillator(REFERENCE_STEPS, 1.0 / rate_hz)
        best = min(best, time.perf_counter() - start)
    return REFERENCE_STEPS / rate_hz / best


REFERENCE_LABEL = "reference loop: pure-Python RK4 of a damped oscillator, a step a sample"
