"""Design sweeps on every core, or on a cluster: one scenario run per point, in parallel.

The points of a sweep are independent runs of one twin, so they spread over workers as they
are: each worker looks the twin up in the registry and runs ``system.sweep`` on its point.

Backends (``--backend``):

* ``process`` (default): a process pool on this machine, ``--jobs`` workers (default: every
  core).
* ``dask``: Dask distributed, on the scheduler at ``--scheduler tcp://host:8786`` or, without
  one, on a local cluster of ``--jobs`` worker processes. Chosen over Ray because it is a
  few pure-Python wheels (Ray is a ~70 MB binary with its own object store and dashboard
  daemons), ships plain functions and arguments with cloudpickle, and a cluster is one
  ``dask scheduler`` plus ``dask worker`` per machine, which vibration labs can run on the
  computers they have.
* ``serial``: in this process, one point after the other (the reference for the speed-up).

A stop (Ctrl-C, which reaches the workers too, or SIGTERM of ``vib-twin``) is the main
process's to take (:mod:`vib_twin.stopping`): the workers never take SIGINT; the pool's are
terminated at once, the Dask points cancelled and the cluster closed, quietly (its workers'
warnings and the cancelled tasks' errors are not the user's business then).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from enum import StrEnum
from functools import partial
from typing import Any

from vib_twin.config import ParameterValue, coerce
from vib_twin.errors import ConfigError
from vib_twin.resources import check_fits
from vib_twin.stopping import sigint_for_main_only
from vib_twin.systems import get_system
from vib_twin.systems.base import SweepPoint

Point = Callable[[float], SweepPoint]  # one run of the sweep, picklable (a partial)


class SweepBackend(StrEnum):
    SERIAL = "serial"
    PROCESS = "process"
    DASK = "dask"


def sweep_point(
    system: str, values: Mapping[str, ParameterValue], parameter: str, value: float
) -> SweepPoint:
    """One point of a sweep, wherever it runs (a module-level function: picklable)."""
    return get_system(system).sweep(values, parameter, [value])[0]


def _serial(
    point: Point, points: Sequence[float], jobs: int, scheduler: str | None
) -> list[SweepPoint]:
    return [point(v) for v in points]


def _process(
    point: Point, points: Sequence[float], jobs: int, scheduler: str | None
) -> list[SweepPoint]:
    with process_pool(max(1, min(jobs, len(points)))) as pool:
        result: list[SweepPoint] = pool.map(point, points, chunksize=1)
    return result


@contextmanager
def process_pool(workers: int, context: Any = multiprocessing) -> Iterator[Any]:
    """A pool of ``workers`` processes (of ``context``: a start method) terminated as the
    block ends, by a stop or an error too: no point runs on. Its workers never take SIGINT
    (the main process's) and die of SIGTERM. A signal that comes while the pool starts
    waits, blocked, until the pool exists: cut half-built, the pool's own thread would
    restart the workers the exit killed, and they would outlive the command."""
    pool = None
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            pool = context.Pool(workers, _dies_of_sigterm)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a stop is raised from here
        yield pool
    finally:
        if pool is not None:
            pool.terminate()


def _dies_of_sigterm() -> None:
    """A pool worker ends at once when the pool terminates it (not as the forked main
    process's handler would have it), a SIGTERM that came while it started included; it
    inherits SIGINT blocked, and keeps it so."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})


def _dask(
    point: Point, points: Sequence[float], jobs: int, scheduler: str | None
) -> list[SweepPoint]:
    with dask_client(jobs, scheduler) as client:
        result: list[SweepPoint] = client.gather(client.map(point, list(points), pure=False))
    return result


@contextmanager
def dask_client(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A Dask client of the scheduler at ``scheduler`` or of a local cluster of ``workers``
    processes, closed after; on a stop or a failed task the rest go unrun, quietly."""
    from distributed import Client, LocalCluster

    cluster: Any = None
    client: Any = None
    try:
        try:
            if scheduler:
                client = Client(scheduler, timeout="5s")
            else:
                with sigint_for_main_only():
                    cluster = LocalCluster(
                        n_workers=workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.CRITICAL,  # their errors come back as results
                    )
                client = Client(cluster)
        except OSError as exc:
            raise ConfigError(
                f"--scheduler {scheduler!r}: cannot reach the Dask scheduler ({exc})"
            ) from None
        yield client
    except BaseException:
        for name in ("distributed", "asyncio", "tornado"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
        _close_quietly(client, cluster)
        raise
    client.close()
    if cluster is not None:
        cluster.close()


def _close_quietly(client: Any, cluster: Any) -> None:
    """Close what was started, best effort: Dask's close can trip over workers still
    closing (an AssertionError in distributed); and not again at exit (its atexit hook)."""
    for part in (client, cluster):
        if part is not None:
            with suppress(Exception):
                part.close()
    if cluster is not None:
        cluster.shutdown_on_close = False


def check_backend(
    backend: str, jobs: int | None, scheduler: str | None
) -> tuple[SweepBackend, int]:
    """(backend, workers) of ``--backend``, ``--jobs`` (default: the cores) and
    ``--scheduler``; ConfigError naming the option for a bad one."""
    try:
        kind = SweepBackend(backend)
    except ValueError:
        raise ConfigError(
            f"--backend {backend!r}; valid: {', '.join(b.value for b in SweepBackend)}"
        ) from None
    workers = (os.cpu_count() or 1) if jobs is None else jobs
    if workers < 1:
        raise ConfigError(f"--jobs {jobs!r}; it must be >= 1")
    if scheduler and kind is not SweepBackend.DASK:
        raise ConfigError("--scheduler is for --backend dask; the process pool is local")
    return kind, workers


SWEEP_BACKENDS = {
    SweepBackend.SERIAL: _serial,
    SweepBackend.PROCESS: _process,
    SweepBackend.DASK: _dask,
}


def run_sweep(
    system: str,
    values: Mapping[str, ParameterValue],
    parameter: str,
    points: Sequence[float],
    backend: str = SweepBackend.PROCESS.value,
    jobs: int | None = None,
    scheduler: str | None = None,
) -> list[SweepPoint]:
    """The sweep's points in order; bad input fails before any worker starts."""
    kind, workers = check_backend(backend, jobs, scheduler)
    if not points:
        raise ConfigError("--values: give at least one value to sweep")
    twin = get_system(system)
    swept = twin.sweep_spec(parameter)
    for value in points:  # every point before any runs: a bad last one costs nothing
        coerce(swept, value, "--values")
    if not (kind is SweepBackend.DASK and scheduler):  # a remote cluster's memory is its own
        at_once = 1 if kind is SweepBackend.SERIAL else min(workers, len(points))
        check_fits(system, twin.held_run(values, messages=False), at_once)
    point = partial(sweep_point, system, dict(values), parameter)
    return SWEEP_BACKENDS[kind](point, points, workers, scheduler)
