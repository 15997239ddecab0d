"""Figures of the ``vib-twin`` command on bags: simulate to a bag, analyze a bag."""

from __future__ import annotations

import contextlib
import io
import re
import shutil
import statistics
import sys
import time
from pathlib import Path

from mcap.reader import make_reader

from bench.figures import Check, Figure, figure
from bench.peak_rss import PEAK_LINE
from bench.procs import BenchError, executable, run_once
from bench.reference import REFERENCE_LABEL, reference_speed
from bench.sizes import Sizes

CAB_SCENARIO = "bumps_both_sides_4p4kmh"
CAB_SCENARIO_S = 16.5  # simulated length of the scenario
CAB_RATE_HZ = 1000.0  # its sample rate (the reference loop's step rate)
# runs of ~50 ms on a shared 2-core machine: the best of 10 filters other processes' bursts
SIMULATE_REPEATS = 10


def simulate_in_process_s(argv: list[str]) -> float:
    """Wall time of one ``vib-twin simulate`` in this process: arguments parsed, model run,
    messages made, bag written and closed (imports and process start not included)."""
    from vib_twin import cli

    parser = cli.build_parser()
    start = time.perf_counter()
    args = parser.parse_args(argv)
    with contextlib.redirect_stdout(io.StringIO()):
        status = args.func(args)
    wall = time.perf_counter() - start
    if status != 0:
        raise BenchError(f"vib-twin {' '.join(argv)} returned status {status}")
    return wall


def simulate_figure(sizes: Sizes, work: Path) -> Figure:
    """Simulated seconds per wall second of ``vib-twin simulate cab_seat`` to a bag, end to
    end in this process (best of ``SIMULATE_REPEATS``, after a short warm-up run that pays
    the one-off imports); the same command as a child process is in the note."""
    argv = ["simulate", "cab_seat", "--scenario", CAB_SCENARIO]
    simulated = CAB_SCENARIO_S
    if sizes.simulate_duration_s > 0:
        argv += ["--duration", str(sizes.simulate_duration_s)]
        simulated = sizes.simulate_duration_s
    simulate_in_process_s([*argv[:4], "--duration", "0.1", "--out", str(work / "warm_up")])
    walls = []
    size_mb = 0.0
    for i in range(SIMULATE_REPEATS):
        out = work / f"simulated_{i}"
        walls.append(simulate_in_process_s([*argv, "--out", str(out)]))
        size_mb = sum(f.stat().st_size for f in out.iterdir()) / 1e6
        shutil.rmtree(out)  # ~20 MB each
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
        [sys.executable, "-m", "bench.peak_rss", executable("vib-twin"), "analyze", str(bag),
         "--json"],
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
        note=f"peak RSS (wait4 ru_maxrss, through bench.peak_rss) of vib-twin analyze on the "
        f"{size_mb:.1f} MB bag ({sizes.analyze_duration_s:g} s; the full run: 1 GB)",
    )
    return [throughput, memory]
