"""The benchmark runner: ``bench --tiny`` writes valid JSON with every figure (no timing
assertions: the numbers depend on the machine; only their consistency is checked)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from vib_twin.bench.commands import FIGURE_NAMES, GROUPS
from vib_twin.bench.figures import BASELINE_CHECKS, Check, figure, is_met

KEYS = {"name", "value", "unit", "baseline", "ratio", "target", "met"}
# the figures judged on a baseline, as the runner declares them
JUDGED_ON_BASELINE = {
    name for group in GROUPS for name, _, _, check in group.specs if check in BASELINE_CHECKS
}
# the only figures whose limit is not the machine (no baseline): loss, memory (unless judged
# on a baseline: a long record's beside a short one's) and an interval's coverage
NO_MACHINE_LIMIT = {
    name
    for name in FIGURE_NAMES
    if name.endswith(("_lost_messages", "_coverage_percent"))
    or (name.endswith("_memory_mb") and name not in JUDGED_ON_BASELINE)
}


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory: pytest.TempPathFactory, repo_root: Path) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    result = subprocess.run(
        [sys.executable, "-m", "vib_twin.cli", "bench", "--quick", "--tiny", "--json", str(out)],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "figure" in result.stdout and "met" in result.stdout  # the readable table
    doc: dict[str, Any] = json.loads(out.read_text())
    return doc


def test_report_has_machine_and_every_figure(tiny_report: dict[str, Any]) -> None:
    machine = tiny_report["machine"]
    for key in ("cpu_model", "cores", "memory_gb", "python", "numpy", "scipy", "rclpy", "date"):
        assert key in machine
    assert tiny_report["quick"] is True
    names = [f["name"] for f in tiny_report["figures"]]
    assert names == list(FIGURE_NAMES)
    for f in tiny_report["figures"]:
        assert KEYS <= set(f), f
        assert "FAILED" not in f["note"], f


def test_ratios_and_verdicts_are_consistent(tiny_report: dict[str, Any]) -> None:
    """Every verdict follows from the figure's own numbers; every figure whose limit is the
    machine carries that limit, measured in the run, as its baseline."""
    for f in tiny_report["figures"]:
        assert isinstance(f["met"], bool)
        baseline, ratio, value, target = f["baseline"], f["ratio"], f["value"], f["target"]
        if f["name"] in NO_MACHINE_LIMIT:
            assert baseline is None and ratio is None, f
        else:
            assert baseline is not None and baseline >= 0, f
            if baseline > 0:
                assert math.isclose(ratio, value / baseline, rel_tol=1e-12), f
            else:  # a floor that was never late: no ratio
                assert ratio is None, f
        if f["check"] == Check.RATIO_AT_LEAST.value:
            assert baseline > 0, f
            assert f["met"] == (ratio >= target), f
        elif f["check"] == Check.RATIO_AT_MOST.value:
            assert baseline > 0, f
            assert f["met"] == (ratio <= target), f
        elif f["check"] == Check.VALUE_BETWEEN.value:
            assert f["met"] == (target <= value <= f["upper"]), f
        elif f["check"] == Check.WITHIN_TWICE_FLOOR.value:
            assert f["met"] == (value <= 2 * baseline + target), f
        elif f["check"] == Check.VALUE_BELOW.value:
            assert f["met"] == (value < target), f
        else:
            assert f["check"] == Check.VALUE_AT_LEAST.value, f
            assert f["met"] == (value >= target), f
    judged = {f["name"] for f in tiny_report["figures"] if f["check"] in BASELINE_CHECKS}
    assert judged == JUDGED_ON_BASELINE


def test_bench_options_name_the_runners_groups() -> None:
    """``vib-twin bench --only`` is defined without importing the runner (a light start-up):
    its list of groups is the runner's."""
    from vib_twin.bench import arguments, commands

    assert arguments.GROUP_KEYS == commands.GROUP_KEYS


def test_verdict_is_computed_never_given() -> None:
    assert figure("x", 3.0, "u", 2.0, Check.RATIO_AT_LEAST, baseline=1.0).met
    assert not figure("x", 1.0, "u", 2.0, Check.RATIO_AT_LEAST, baseline=1.0).met
    assert figure("x", 299.0, "MB", 300.0, Check.VALUE_BELOW).met
    assert not figure("x", 300.0, "MB", 300.0, Check.VALUE_BELOW).met
    assert figure("x", 1.2, "MB", 1.2, Check.RATIO_AT_MOST, baseline=1.0).met
    assert not figure("x", 1.3, "MB", 1.2, Check.RATIO_AT_MOST, baseline=1.0).met
    assert figure("x", 99.0, "%", 90.0, Check.VALUE_BETWEEN, upper=99.0).met
    assert not figure("x", 100.0, "%", 90.0, Check.VALUE_BETWEEN, upper=99.0).met
    assert not figure("x", 89.0, "%", 90.0, Check.VALUE_BETWEEN, upper=99.0).met
    assert not figure("x", 95.0, "%", 90.0, Check.VALUE_BETWEEN).met  # no upper end given
    assert not is_met(Check.VALUE_AT_LEAST, math.nan, None, 1.0)
    assert not is_met(Check.RATIO_AT_LEAST, 1.0, None, 0.5)
    # late share against the floor: at most 2 x floor + target (percentage points)
    assert figure("x", 0.5, "%", 0.1, Check.WITHIN_TWICE_FLOOR, baseline=0.2).met
    assert not figure("x", 0.51, "%", 0.1, Check.WITHIN_TWICE_FLOOR, baseline=0.2).met
    never_late = figure("x", 0.1, "%", 0.1, Check.WITHIN_TWICE_FLOOR, baseline=0.0)
    assert never_late.met and math.isnan(never_late.ratio or 0.0)
    assert not figure("x", 0.11, "%", 0.1, Check.WITHIN_TWICE_FLOOR, baseline=0.0).met
    assert not is_met(Check.WITHIN_TWICE_FLOOR, 0.0, None, 0.1, None)  # no floor measured
    # a reference beside an absolute target: the ratio is shown, the value judged
    beside = figure("x", 600.0, "sim s / wall s", 500.0, Check.VALUE_AT_LEAST, baseline=2000.0)
    assert beside.met and beside.ratio == pytest.approx(0.3)


def test_live_timing_definitions() -> None:
    """vib_twin/bench/jitter.py's late / jitter / loss on a synthetic stream (no live run)."""
    import numpy as np

    from vib_twin.bench.jitter import PERIOD_NS, Stream, timing
    from vib_twin.bench.procs import BenchError

    stamps = np.delete(np.arange(10) * PERIOD_NS, 5)  # sample 5 lost
    times = stamps + 50_000  # a constant latency is no lateness
    times[3] += 2_000_000  # sample 3 two periods late
    t = timing({"/a": Stream(stamps, times)}, expected=10)
    assert (t.lost, t.late, t.measured) == (1, 1, 9)
    assert t.lateness_max_ms == pytest.approx(2.0)
    assert t.jitter_max_ms == pytest.approx(2.0)  # 3 - 2 and 4 - 3; never across the gap
    assert timing({"/a": Stream(stamps, stamps)}, 10).jitter_max_ms == 0.0
    twice = np.concatenate([stamps, stamps])
    with pytest.raises(BenchError, match="another graph"):
        timing({"/a": Stream(twice, twice)}, 10)


def test_publish_timing_of_the_deadline_loop() -> None:
    from vib_twin.nodes.common import PublishTiming

    timing = PublishTiming(1e6)
    for k, lateness in enumerate([0, 20_000, 1_500_000, 0]):
        timing.record(k * 1_000_000 + lateness, k * 1_000_000)
    assert (timing.count, timing.late, timing.max_lateness_ns) == (4, 1, 1_500_000)
    assert timing.max_jitter_ns == pytest.approx(1_500_000)
    assert timing.summary().startswith("publish timing: 4 samples, 1 late")


def test_reference_loop_integrates_the_oscillator() -> None:
    """The reference loop really steps the damped oscillator: RK4's global error after n
    steps is about n (omega h)^5 / 120 of the amplitude (its local error per step)."""
    from vib_twin.bench.reference import OMEGA, ZETA, _rk4_oscillator

    steps, h = 1000, 1e-3
    t = steps * h
    wd = OMEGA * math.sqrt(1.0 - ZETA**2)
    exact = math.exp(-ZETA * OMEGA * t) * (math.cos(wd * t) + ZETA * OMEGA / wd * math.sin(wd * t))
    bound = steps * (OMEGA * h) ** 5 / 120.0
    assert abs(_rk4_oscillator(steps, h) - exact) <= bound
    assert abs(_rk4_oscillator(steps, h) - math.cos(wd * t)) > bound  # damping is in it


def test_recorder_ladders_step_down_and_pick_the_zero_loss_rate() -> None:
    """Both subscribers start as fast as the publisher can; a run that lost messages or
    fell behind is repeated at RATE_STEP of what it published; the zero-loss rate is the
    fastest loss-free run's."""
    from vib_twin.bench.live import RATE_STEP, LoadRun, ladders, zero_loss

    asked: tuple[list[float], list[float]] = ([], [])

    def runner(i: int, sustains: float) -> Any:
        def run(rate: float) -> LoadRun:
            asked[i].append(rate)
            sent = 50_000.0 if rate <= 0 else rate
            lost = 0 if sent <= sustains else 100
            got = min(sent, sustains)
            return LoadRun(rate, 10_000, sent, 10.0, 10_000 - lost, got, 2.0, 4.0)

        return run

    take, record = ladders((runner(0, 60_000.0), runner(1, 42_000.0)), 3)
    assert asked[0] == [0.0]  # kept pace at once
    assert asked[1] == [
        0.0,
        pytest.approx(RATE_STEP * 50_000.0),
        pytest.approx(RATE_STEP**2 * 50_000.0),
    ]
    assert [r.lost for r in record] == [100, 100, 0]
    best_take, best_record = zero_loss(take), zero_loss(record)
    assert best_take is not None and best_take.rate == 50_000.0
    assert best_record is not None and best_record.rate == pytest.approx(RATE_STEP**2 * 50_000.0)
    assert zero_loss(record[:2]) is None


def test_missing_samples_are_named_as_ranges() -> None:
    import numpy as np

    from vib_twin.bench.jitter import PERIOD_NS, Stream, missing_samples

    k = np.array([2, 3, 4, 8, 9], dtype=np.int64)
    streams = {"/a": Stream(k * PERIOD_NS, k), "/b": Stream(np.arange(11) * PERIOD_NS, k)}
    assert missing_samples(streams, 11) == "/a lacks k = 0-1, 5-7, 10"


def test_floor_line_is_read_from_the_deadline_loop_summary() -> None:
    from vib_twin.bench.jitter import FLOOR_LINE
    from vib_twin.nodes.common import PublishTiming

    timing = PublishTiming(1e6)
    for k, lateness in enumerate([0, 30_000, 2_500_000, 0, 0]):
        timing.record(k * 1_000_000 + lateness, k * 1_000_000)
    timing.scheduling = "SCHED_FIFO priority 11, 3 threads"
    match = FLOOR_LINE.search(timing.summary())
    assert match is not None
    assert (int(match.group(1)), int(match.group(2))) == (5, 1)
    assert match.group(4) == "SCHED_FIFO priority 11, 3 threads"
