"""Design sweep on every core: the process pool against the same sweep run serially."""

from __future__ import annotations

import os
import time

import numpy as np

from bench.figures import Check, Figure, figure
from bench.procs import BenchError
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
    for backend in ("serial", "process", "dask"):  # dask: a local cluster of `cores` workers
        started = time.perf_counter()
        results[backend] = run_sweep("cab_seat", values, "mount_stiffness", points, backend)
        timings[backend] = time.perf_counter() - started
    serial = [p.metrics for p in results["serial"]]
    same = {b: [p.metrics for p in results[b]] == serial for b in ("process", "dask")}
    cores = os.cpu_count() or 1
    if not all(same.values()):
        raise BenchError(f"sweep results differ from the serial sweep: {same}")
    return figure(
        "sweep_process_pool_speedup",
        len(points) / timings["process"],
        "points/s",
        1.7,
        Check.RATIO_AT_LEAST,
        baseline=len(points) / timings["serial"],
        baseline_label="the same sweep, serial",
        note=f"{len(points)} points of {sizes.sweep_duration_s:g} s on {cores} cores (pool "
        "start included); results identical to the serial sweep. --backend dask on a local "
        f"cluster of {cores} workers (cluster start included): "
        f"{len(points) / timings['dask']:.2f} points/s, results identical",
    )
