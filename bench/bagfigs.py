"""Figures of the ``vib-twin`` command on bags: simulate to a bag, analyze a bag."""

from __future__ import annotations

import time
from pathlib import Path

from mcap.reader import make_reader

from bench.figures import Check, Figure, figure
from bench.procs import executable, run_once
from bench.sizes import Sizes

CAB_SCENARIO = "bumps_both_sides_4p4kmh"
CAB_SCENARIO_S = 16.5  # simulated length of the scenario


def simulate_figure(sizes: Sizes, work: Path) -> Figure:
    out = work / "simulated"
    argv = [executable("vib-twin"), "simulate", "cab_seat", "--scenario", CAB_SCENARIO]
    simulated = CAB_SCENARIO_S
    if sizes.simulate_duration_s > 0:
        argv += ["--duration", str(sizes.simulate_duration_s)]
        simulated = sizes.simulate_duration_s
    done = run_once(work, "simulate", [*argv, "--out", str(out)], timeout_s=600.0)
    size_mb = sum(f.stat().st_size for f in out.iterdir()) / 1e6
    return figure(
        "simulate_to_bag_cab_seat",
        simulated / done.wall_s,
        "sim s / wall s",
        200.0,
        Check.VALUE_AT_LEAST,
        note=f"vib-twin simulate cab_seat --scenario {CAB_SCENARIO}: {simulated:g} s "
        f"simulated in {done.wall_s:.2f} s wall (process start included), {size_mb:.1f} MB bag",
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
        work, "analyze", [executable("vib-twin"), "analyze", str(bag), "--json"], 3600.0
    )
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
        done.peak_rss_mb,
        "MB",
        300.0,
        Check.VALUE_BELOW,
        note=f"peak RSS (wait4 ru_maxrss) of vib-twin analyze on the {size_mb:.1f} MB bag; "
        "the issue asks for 1 GB bags: --analyze-seconds sets the size",
    )
    return [throughput, memory]
