"""Design sweep on every core: the process pool against the same sweep run serially."""

from __future__ import annotations

import os
import time

import numpy as np

from bench.figures import Check, Figure, figure
from bench.sizes import Sizes
from vib_twin.sweep import run_sweep
from vib_twin.systems import get_system, load_values

MOUNT_STIFFNESS_RANGE = (0.5e6, 8e6)  # N/m: the paper's range of mount stiffness


def sweep_figure(sizes: Sizes) -> Figure:
    """Points per wall second of ``--backend process`` (every core) over ``serial``, the
    same points of the ISO 8608 class C road, timed in this process (no CLI start-up)."""
    points = np.geomspace(*MOUNT_STIFFNESS_RANGE, sizes.sweep_points).tolist()
    values = load_values(
        get_system("cab_seat"),
        None,
        {"scenario": "iso8608_class_c", "duration": sizes.sweep_duration_s},
    )
    timings = {}
    results = {}
    for backend in ("serial", "process"):
        started = time.perf_counter()
        results[backend] = run_sweep("cab_seat", values, "mount_stiffness", points, backend)
        timings[backend] = time.perf_counter() - started
    same = [p.metrics for p in results["serial"]] == [p.metrics for p in results["process"]]
    cores = os.cpu_count() or 1
    return figure(
        "sweep_process_pool_speedup",
        len(points) / timings["process"],
        "points/s",
        1.7,
        Check.RATIO_AT_LEAST,
        baseline=len(points) / timings["serial"],
        baseline_label="the same sweep, serial",
        note=f"{len(points)} points of {sizes.sweep_duration_s:g} s on {cores} cores; "
        f"results {'identical' if same else 'DIFFER'} to the serial sweep",
    )
