"""The vibration monitor's metrics: the same numbers as `vib-twin analyze`, and its verdicts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vib_twin.analysis.cab_seat import analyze_bag
from vib_twin.analysis.monitor import ImuMonitor, Level, Profile
from vib_twin.bag.reader import Bag


@pytest.fixture(scope="module")
def reference_bag(repo_root: Path) -> Path:
    return repo_root / "bags" / "reference" / "cab_seat_bumps_both_sides_400hz"


def test_monitor_of_a_whole_stream_equals_the_bag_analysis(reference_bag: Path) -> None:
    with Bag(reference_bag) as bag:
        series = bag.imu("/seat/imu")
        expected = analyze_bag(bag)
    monitor = ImuMonitor("/seat/imu", Profile.SEAT)
    for ns, a in zip(series.stamp_ns, series.linear_acceleration, strict=True):
        monitor.add(int(ns), (float(a[0]), float(a[1]), float(a[2])))
    report = monitor.report()
    iso = expected["seat_vertical_iso2631"]
    z = expected["topics"]["/seat/imu"]["linear_acceleration"]["z"]
    for key in ("a_w", "mtvv", "vdv", "crest_factor", "a8"):
        assert report.values[key] == iso[key], key  # the same functions on the same data
    assert report.values["verdict"] == iso["verdict"]
    assert report.values["rms_z"] == z["rms"]
    assert report.values["total_power_0_50hz_z"] == z["total_power_0_50hz"]
    # the bump crossing is above the action value (the analysis' verdict): WARN
    assert iso["a8"] > 0.5 and report.level is Level.WARN and "action value" in report.message


def test_levels_follow_the_directive_and_the_table_band() -> None:
    fs, t = 400.0, np.arange(0, 8.0, 1 / 400.0)
    for amplitude, level in ((0.3, Level.OK), (1.0, Level.WARN), (2.5, Level.ERROR)):
        # a 4 Hz vertical sine: Wk ~ 1 there, so a_w ~ amplitude / sqrt(2)
        monitor = ImuMonitor("/seat/imu", Profile.SEAT)
        for k, tk in enumerate(t):
            monitor.add(
                int(k * 1e9 / fs), (0.0, 0.0, 9.80665 + amplitude * math.sin(8 * math.pi * tk))
            )
        report = monitor.report()
        assert report.level is level, (amplitude, report.message)
        assert report.values["a_w"] == pytest.approx(amplitude / math.sqrt(2), rel=0.1)
    table = ImuMonitor("/table/imu", Profile.TABLE, settling_band=1e-3)
    decay = 5e-3 * np.exp(-t) * np.sin(2 * math.pi * 2 * t)
    for k in range(t.size):
        table.add(int(k * 1e9 / fs), (float(decay[k]), 0.0, 9.80665))
        if k == 400:
            assert table.report().level is Level.WARN  # still ringing
    final = table.report()
    assert final.level is Level.OK and final.values["running_rms_1s"] < 1e-3


def test_bad_samples_are_refused_without_losing_the_stream() -> None:
    monitor = ImuMonitor("/seat/imu", Profile.SEAT)
    monitor.add(1_000, (0.0, 0.0, 9.8))
    with pytest.raises(ValueError, match="non-finite"):
        monitor.add(2_000, (math.nan, 0.0, 9.8))
    with pytest.raises(ValueError, match="not after the previous"):
        monitor.add(1_000, (0.0, 0.0, 9.8))
    assert monitor.stamps == [1_000]
    assert monitor.report().message.startswith("collecting")
