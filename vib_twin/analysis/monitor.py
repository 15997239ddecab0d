"""Running vibration metrics of an IMU stream, as ``vib-twin analyze`` computes them.

A monitor keeps the samples it has seen and evaluates the very functions the bag analysis
uses (r.m.s., total power 0-50 Hz by Parseval, ISO 2631-1 Wk/Wd with running r.m.s. and
VDV), so at the end of a replayed bag its numbers equal the analysis of that bag. The
verdict of a seat stream is the EU 2002/44/EC one on A(8) (action 0.5, limit 1.15 m/s^2,
the worst axis with k = 1.4 on x/y); of a table stream, the 1 s running r.m.s. of the
acceleration against a settling band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum

import numpy as np

from vib_twin.analysis.cab_seat import BAND_HZ, sample_rate
from vib_twin.analysis.iso2631 import (
    ACTION_VALUE_MS2,
    LIMIT_VALUE_MS2,
    TAU_RUNNING_RMS_S,
    Weighting,
    running_rms,
    whole_body_metrics,
)
from vib_twin.analysis.spectra import rms, total_power

HORIZONTAL_AXIS_FACTOR = 1.4  # k of 2002/44/EC for x and y
MIN_SAMPLES = 16


class Profile(StrEnum):
    SEAT = "seat"  # a human on it: ISO 2631-1 and the 2002/44/EC exposure values
    TABLE = "table"  # precision equipment on it: a settling band


class Level(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class MonitorReport:
    level: Level
    message: str
    values: dict[str, float | str]


@dataclass
class ImuMonitor:
    """Metrics of one IMU topic; ``add`` refuses what would corrupt them (ValueError)."""

    topic: str
    profile: Profile
    start_at_rest: bool = True
    settling_band: float = 1.6e-4  # m/s^2, 1 s r.m.s.: ~1 um at the table's 2 Hz modes
    stamps: list[int] = field(default_factory=list)
    samples: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, stamp_ns: int, acceleration: tuple[float, float, float]) -> None:
        if not all(math.isfinite(v) for v in acceleration):
            raise ValueError(f"non-finite linear_acceleration {acceleration!r}")
        if self.stamps and stamp_ns <= self.stamps[-1]:
            raise ValueError(
                f"stamp {stamp_ns} ns is not after the previous one ({self.stamps[-1]} ns)"
            )
        self.stamps.append(int(stamp_ns))
        self.samples.append(acceleration)

    def report(self) -> MonitorReport:
        n = len(self.stamps)
        if n < MIN_SAMPLES:
            return MonitorReport(
                Level.OK, f"collecting ({n} of {MIN_SAMPLES} samples)", {"samples": float(n)}
            )
        fs = sample_rate(np.array(self.stamps, dtype=np.int64), self.topic)
        acc = np.array(self.samples, dtype=np.float64)
        values: dict[str, float | str] = {
            "samples": float(n),
            "duration_s": (self.stamps[-1] - self.stamps[0]) * 1e-9,
            "sample_rate_hz": fs,
        }
        high = min(BAND_HZ[1], fs / 2.0)
        for i, axis in enumerate("xyz"):
            values[f"rms_{axis}"] = rms(acc[:, i])
            values[f"total_power_0_50hz_{axis}"] = total_power(acc[:, i], fs, BAND_HZ[0], high)
        if self.profile is Profile.SEAT:
            return self._seat(acc, fs, values)
        return self._table(acc, fs, values)

    def _seat(self, acc: np.ndarray, fs: float, values: dict[str, float | str]) -> MonitorReport:
        if acc.shape[0] < fs * TAU_RUNNING_RMS_S:
            return MonitorReport(Level.OK, "collecting (under 1 s of data)", values)
        worst = 0.0
        for i, axis in enumerate("xyz"):
            vertical = axis == "z"
            metrics = whole_body_metrics(
                acc[:, i],
                fs,
                Weighting.WK if vertical else Weighting.WD,
                axis_factor=1.0 if vertical else HORIZONTAL_AXIS_FACTOR,
                start_at_rest=self.start_at_rest,
            )
            suffix = "" if vertical else f"_{axis}"  # the vertical ones as `analyze` names them
            for key, value in metrics.as_dict().items():
                values[f"{key}{suffix}"] = value
            worst = max(worst, metrics.a8)
        if worst > LIMIT_VALUE_MS2:
            level, what = Level.ERROR, f"above the limit value {LIMIT_VALUE_MS2} m/s^2"
        elif worst > ACTION_VALUE_MS2:
            level, what = Level.WARN, f"above the action value {ACTION_VALUE_MS2} m/s^2"
        else:
            level, what = Level.OK, f"below the action value {ACTION_VALUE_MS2} m/s^2"
        return MonitorReport(level, f"A(8) {worst:.3f} m/s^2 (worst axis) {what}", values)

    def _table(self, acc: np.ndarray, fs: float, values: dict[str, float | str]) -> MonitorReport:
        window = round(fs * TAU_RUNNING_RMS_S)
        if acc.shape[0] < window:
            return MonitorReport(Level.OK, "collecting (under 1 s of data)", values)
        recent = acc[-window:] - acc[-window:].mean(axis=0)
        level_now = float(np.sqrt(np.mean(recent**2, axis=0)).max())
        values["running_rms_1s"] = level_now
        values["peak_running_rms_1s"] = float(
            max(np.max(running_rms(acc[:, i] - acc[:, i].mean(), fs)) for i in range(3))
        )
        values["settling_band"] = self.settling_band
        if level_now <= self.settling_band:
            return MonitorReport(Level.OK, f"settled: {level_now:.3g} m/s^2 in band", values)
        level = Level.WARN if level_now <= 10 * self.settling_band else Level.ERROR
        return MonitorReport(
            level,
            f"not settled: 1 s r.m.s. {level_now:.3g} m/s^2 > band {self.settling_band:g}",
            values,
        )
