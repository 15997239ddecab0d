"""Design sweep on every core: its speed-up against what the pool allows on this machine.

The speed-up of ``--backend process`` over ``serial`` is bounded by the machine, not only by
the sweep: cores that are hyperthreads of one another, other processes on them, the pool's
start (processes forked, results sent back). So the baseline is the speed-up of a pure
CPU-bound task (a Python integer loop: no I/O, no memory traffic to speak of) through the
same pool (a ``ProcessPoolExecutor`` of as many workers, one task per point, the pool's
start included), each task calibrated to take as long as a serial sweep point. The ratio is
the sweep's speed-up over that one: 1 when the sweep scales as well as the machine lets
any work scale.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from vib_twin.bench.figures import Check, Figure, figure
from vib_twin.bench.procs import BenchError
from vib_twin.bench.sizes import Level, Sizes
from vib_twin.sweep import run_sweep
from vib_twin.systems import get_system, load_values

MOUNT_STIFFNESS_RANGE = (0.5e6, 8e6)  # N/m: the paper's range of mount stiffness
SPEEDUP_TARGET = 0.8  # of the CPU-bound task's speed-up
CALIBRATION_ITERATIONS = 200_000  # loop iterations timed to size the CPU-bound task


def cpu_bound(iterations: int) -> int:
    """The baseline's task: an integer recurrence (module level: the pool pickles it)."""
    acc = 0
    for i in range(iterations):
        acc = (acc * 31 + i) & 0xFFFFFFFF
    return acc


def _pool_wall(task: Callable[[int], object], args: list[int], workers: int) -> float:
    """Wall time of ``task`` over ``args`` on a fresh pool (start included), the way
    ``vib_twin.sweep``'s process backend runs its points."""
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(task, a) for a in args]
        for f in futures:
            f.result()
    return time.perf_counter() - start


def _serial_wall(task: Callable[[int], object], args: list[int]) -> float:
    start = time.perf_counter()
    for a in args:
        task(a)
    return time.perf_counter() - start


def _iterations_for(seconds: float) -> int:
    """CPU-bound iterations that take ``seconds`` here (best of 3 calibrations)."""
    best = min(_serial_wall(cpu_bound, [CALIBRATION_ITERATIONS]) for _ in range(3))
    return max(1000, int(CALIBRATION_ITERATIONS * seconds / best))


def sweep_figure(sizes: Sizes) -> Figure:
    """Speed-up of ``--backend process`` (every core) over ``serial`` on the same points of
    the ISO 8608 class C road, timed in this process (no CLI start-up), against the speed-up
    of the CPU-bound task through the same pool."""
    points = np.geomspace(*MOUNT_STIFFNESS_RANGE, sizes.sweep_points).tolist()
    values = load_values(
        get_system("cab_seat"),
        None,
        {"scenario": "iso8608_class_c", "duration": sizes.sweep_duration_s},
    )
    cores = os.cpu_count() or 1
    workers = max(1, min(cores, len(points)))
    serial_result = run_sweep("cab_seat", values, "mount_stiffness", points, "serial")
    walls: dict[str, float] = {}

    def timed(key: str, wall: float) -> None:
        walls[key] = min(walls.get(key, float("inf")), wall)

    cpu_args: list[int] = []
    for _ in range(sizes.sweep_rounds):
        for backend in ("serial", "process"):
            started = time.perf_counter()
            got = run_sweep("cab_seat", values, "mount_stiffness", points, backend)
            timed(backend, time.perf_counter() - started)
            if [p.metrics for p in got] != [p.metrics for p in serial_result]:
                raise BenchError(f"the {backend} sweep's results differ from the first serial")
        if not cpu_args:  # sized once, from the best serial sweep so far
            cpu_args = [_iterations_for(walls["serial"] / len(points))] * len(points)
        timed("cpu_serial", _serial_wall(cpu_bound, cpu_args))
        timed("cpu_process", _pool_wall(cpu_bound, cpu_args, workers))
    dask_note = "--backend dask: not run at --tiny (test_sweep_backends runs it)"
    if sizes.level is not Level.TINY:  # a cluster's start is most of a tiny run's time
        started = time.perf_counter()
        dask = run_sweep("cab_seat", values, "mount_stiffness", points, "dask")
        dask_wall = time.perf_counter() - started
        if [p.metrics for p in dask] != [p.metrics for p in serial_result]:
            raise BenchError("the dask sweep's results differ from the serial sweep")
        dask_note = (
            f"--backend dask on a local cluster of {cores} workers (cluster start included): "
            f"{len(points) / dask_wall:.2f} points/s, results identical"
        )
    speedup = walls["serial"] / walls["process"]
    machine = walls["cpu_serial"] / walls["cpu_process"]
    n = len(points)
    return figure(
        "sweep_process_pool_speedup",
        speedup,
        "x",
        SPEEDUP_TARGET,
        Check.RATIO_AT_LEAST,
        baseline=machine,
        baseline_label="speed-up of a CPU-bound task (one per point) through the same pool",
        note=f"{n} points of {sizes.sweep_duration_s:g} s on {cores} cores, {workers} "
        f"workers (pool start included), best of {sizes.sweep_rounds}: serial "
        f"{walls['serial']:.3f} s ({n / walls['serial']:.1f} points/s), process pool "
        f"{walls['process']:.3f} s ({n / walls['process']:.1f} points/s); results "
        f"identical to the serial sweep. Baseline: {n} tasks of {cpu_args[0]} iterations of "
        f"an integer loop (as long as a serial point), serial {walls['cpu_serial']:.3f} s, "
        f"same pool {walls['cpu_process']:.3f} s. {dask_note}",
    )
