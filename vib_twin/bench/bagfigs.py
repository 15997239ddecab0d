"""Figures of the ``vib-twin`` command on bags: simulate to a bag, analyze a bag."""

from __future__ import annotations

import json
import re
import statistics
import sys
import time
from pathlib import Path

from mcap.reader import make_reader

from vib_twin.bench.figures import Check, Figure, figure
from vib_twin.bench.peak_rss import PEAK_LINE
from vib_twin.bench.procs import BenchError, executable, run_once
from vib_twin.bench.reference import REFERENCE_LABEL, reference_speed
from vib_twin.bench.sizes import Sizes

CAB_SCENARIO = "bumps_both_sides_4p4kmh"
CAB_SCENARIO_S = 16.5  # simulated length of the scenario
CAB_RATE_HZ = 1000.0  # its sample rate (the reference loop's step rate)
# runs of ~50 ms on a shared 2-core machine: the best of 10 filters other processes' bursts
SIMULATE_REPEATS = 10


def simulate_figure(sizes: Sizes, work: Path) -> Figure:
    """Simulated seconds per wall second of ``vib-twin simulate cab_seat`` to a bag, end to
    end inside one process (best of ``SIMULATE_REPEATS``, after a short warm-up run that pays
    the one-off imports: :mod:`vib_twin.bench.simulate_walls`); the same command as a process
    of its own is in the note."""
    argv = ["simulate", "cab_seat", "--scenario", CAB_SCENARIO]
    simulated = CAB_SCENARIO_S
    if sizes.simulate_duration_s > 0:
        argv += ["--duration", str(sizes.simulate_duration_s)]
        simulated = sizes.simulate_duration_s
    timed = run_once(
        work,
        "simulate_walls",
        [sys.executable, "-m", "vib_twin.bench.simulate_walls", str(SIMULATE_REPEATS),
         str(work), *argv],
        timeout_s=600.0,
    )  # fmt: skip
    lines = timed.stdout.strip().splitlines()
    if not lines:
        raise BenchError("simulate_walls printed nothing")
    measured = json.loads(lines[-1])
    walls: list[float] = measured["walls_s"]
    size_mb = float(measured["bag_mb"])
    wall = min(walls)
    done = run_once(
        work,
        "simulate",
        [executable("vib-twin"), *argv, "--out", str(work / "simulated_process")],
        timeout_s=600.0,
    )
    return figure(
        "simulate_to_bag_cab_seat",
        simulated / wall,
        "sim s / wall s",
        200.0,
        Check.VALUE_AT_LEAST,
        baseline=reference_speed(CAB_RATE_HZ),
        baseline_label=REFERENCE_LABEL,
        note=f"vib-twin simulate cab_seat --scenario {CAB_SCENARIO} in-process: {simulated:g} s "
        f"simulated in {wall * 1e3:.1f} ms wall (best of {len(walls)}, median "
        f"{statistics.median(walls) * 1e3:.1f} ms: model, messages, {size_mb:.1f} MB bag "
        f"closed); as a command {done.wall_s:.2f} s (process start and imports included)",
    )


def sequential_read_s(bag: Path) -> tuple[float, int]:
    """Wall time of reading every message of the bag's MCAP files in order (raw)."""
    start = time.perf_counter()
    count = 0
    for file in sorted(bag.glob("*.mcap")):
        with file.open("rb") as stream:
            for _, _, message in make_reader(stream).iter_messages():
                count += len(message.data) > 0
    return time.perf_counter() - start, count


def analyze_figures(sizes: Sizes, work: Path) -> list[Figure]:
    bag = work / "analyze_bag"
    run_once(
        work,
        "make_analyze_bag",
        [
            executable("vib-twin"),
            "simulate",
            "cab_seat",
            "--scenario",
            CAB_SCENARIO,
            "--set",
            f"duration={sizes.analyze_duration_s}",
            "--out",
            str(bag),
        ],
        timeout_s=3600.0,
    )
    size_mb = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
    read_s, count = sequential_read_s(bag)  # also warms the page cache for both
    read_s, count = sequential_read_s(bag)
    done = run_once(
        work,
        "analyze",
        [sys.executable, "-m", "vib_twin.bench.peak_rss", executable("vib-twin"), "analyze",
         str(bag), "--json"],
        3600.0,
    )  # fmt: skip
    peak = re.search(rf"{PEAK_LINE} (\d+)", done.stderr)
    if peak is None:
        raise BenchError(f"analyze: no '{PEAK_LINE}' line: {done.stderr[-300:]}")
    throughput = figure(
        "analyze_vs_sequential_read",
        size_mb / done.wall_s,
        "MB/s",
        0.5,
        Check.RATIO_AT_LEAST,
        baseline=size_mb / read_s,
        baseline_label="mcap make_reader().iter_messages() over the same file (raw)",
        note=f"vib-twin analyze of a {size_mb:.1f} MB cab bag ({sizes.analyze_duration_s:g} s, "
        f"{count} messages): {done.wall_s:.2f} s (process start included) vs raw read "
        f"{read_s:.2f} s",
    )
    memory = figure(
        "analyze_peak_memory_mb",
        int(peak.group(1)) / 1024.0,
        "MB",
        300.0,
        Check.VALUE_BELOW,
        note=f"peak RSS (wait4 ru_maxrss, through vib_twin.bench.peak_rss) of vib-twin analyze "
        f"on the {size_mb:.1f} MB bag ({sizes.analyze_duration_s:g} s; the full run: 1 GB)",
    )
    return [throughput, memory]
