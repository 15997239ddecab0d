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

from bench.commands import FIGURE_NAMES, GROUPS
from bench.figures import Check, figure, is_met

KEYS = {"name", "value", "unit", "baseline", "ratio", "target", "met"}
# the figures compared with a baseline, as the runner declares them
RATIO_FIGURES = {
    name for group in GROUPS for name, _, _, check in group.specs if check is Check.RATIO_AT_LEAST
}


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory: pytest.TempPathFactory, repo_root: Path) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    result = subprocess.run(
        [sys.executable, "-m", "bench.commands", "--quick", "--tiny", "--json", str(out)],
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
    for f in tiny_report["figures"]:
        assert isinstance(f["met"], bool)
        if f["name"] in RATIO_FIGURES:
            assert f["baseline"] is not None and f["baseline"] > 0, f
            assert math.isclose(f["ratio"], f["value"] / f["baseline"], rel_tol=1e-12), f
            assert f["met"] == (f["ratio"] >= f["target"]), f
        else:
            assert f["baseline"] is None and f["ratio"] is None, f
            below = f["check"] == Check.VALUE_BELOW.value
            expected = f["value"] < f["target"] if below else f["value"] >= f["target"]
            assert f["met"] == expected, f


def test_verdict_is_computed_never_given() -> None:
    assert figure("x", 3.0, "u", 2.0, Check.RATIO_AT_LEAST, baseline=1.0).met
    assert not figure("x", 1.0, "u", 2.0, Check.RATIO_AT_LEAST, baseline=1.0).met
    assert figure("x", 299.0, "MB", 300.0, Check.VALUE_BELOW).met
    assert not figure("x", 300.0, "MB", 300.0, Check.VALUE_BELOW).met
    assert not is_met(Check.VALUE_AT_LEAST, math.nan, None, 1.0)
    assert not is_met(Check.RATIO_AT_LEAST, 1.0, None, 0.5)


def test_live_timing_definitions() -> None:
    """bench/jitter.py's late / jitter / loss on a synthetic stream (no live run)."""
    import numpy as np

    from bench.jitter import PERIOD_NS, Stream, timing
    from bench.procs import BenchError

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
