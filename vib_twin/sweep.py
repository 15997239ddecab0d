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
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from enum import StrEnum
from typing import Any, Protocol

from vib_twin.config import ParameterValue
from vib_twin.errors import ConfigError
from vib_twin.systems import get_system
from vib_twin.systems.base import SweepPoint


class SweepBackend(StrEnum):
    SERIAL = "serial"
    PROCESS = "process"
    DASK = "dask"


def sweep_point(
    system: str, values: Mapping[str, ParameterValue], parameter: str, value: float
) -> SweepPoint:
    """One point of a sweep, wherever it runs (a module-level function: picklable)."""
    return get_system(system).sweep(values, parameter, [value])[0]


class SweepRunner(Protocol):
    def __init__(self, jobs: int, scheduler: str | None) -> None: ...

    def run(
        self,
        system: str,
        values: Mapping[str, ParameterValue],
        parameter: str,
        points: Sequence[float],
    ) -> list[SweepPoint]: ...


class SerialSweep:
    def __init__(self, jobs: int, scheduler: str | None) -> None:
        del jobs, scheduler

    def run(
        self,
        system: str,
        values: Mapping[str, ParameterValue],
        parameter: str,
        points: Sequence[float],
    ) -> list[SweepPoint]:
        return [sweep_point(system, values, parameter, v) for v in points]


class ProcessSweep:
    def __init__(self, jobs: int, scheduler: str | None) -> None:
        if scheduler:
            raise ConfigError("--scheduler is for --backend dask; the process pool is local")
        self.jobs = jobs

    def run(
        self,
        system: str,
        values: Mapping[str, ParameterValue],
        parameter: str,
        points: Sequence[float],
    ) -> list[SweepPoint]:
        workers = max(1, min(self.jobs, len(points)))
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(sweep_point, system, dict(values), parameter, v) for v in points]
            return [f.result() for f in futures]


class DaskSweep:
    def __init__(self, jobs: int, scheduler: str | None) -> None:
        self.jobs = jobs
        self.scheduler = scheduler

    def run(
        self,
        system: str,
        values: Mapping[str, ParameterValue],
        parameter: str,
        points: Sequence[float],
    ) -> list[SweepPoint]:
        from distributed import Client, LocalCluster

        cluster: Any = None
        try:
            if self.scheduler:
                client = Client(self.scheduler, timeout="5s")
            else:
                cluster = LocalCluster(
                    n_workers=self.jobs, threads_per_worker=1, processes=True,
                    dashboard_address=None,
                )  # fmt: skip
                client = Client(cluster)
        except OSError as exc:
            raise ConfigError(
                f"--scheduler {self.scheduler!r}: cannot reach the Dask scheduler ({exc})"
            ) from None
        try:
            futures = client.map(
                sweep_point, [system] * len(points), [dict(values)] * len(points),
                [parameter] * len(points), list(points), pure=False,
            )  # fmt: skip
            result: list[SweepPoint] = client.gather(futures)
            return result
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


SWEEP_BACKENDS: dict[SweepBackend, type[SweepRunner]] = {
    SweepBackend.SERIAL: SerialSweep,
    SweepBackend.PROCESS: ProcessSweep,
    SweepBackend.DASK: DaskSweep,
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
    try:
        kind = SweepBackend(backend)
    except ValueError:
        raise ConfigError(
            f"--backend {backend!r}; valid: {', '.join(b.value for b in SweepBackend)}"
        ) from None
    workers = (os.cpu_count() or 1) if jobs is None else jobs
    if workers < 1:
        raise ConfigError(f"--jobs {jobs!r}; it must be >= 1")
    if not points:
        raise ConfigError("--values: give at least one value to sweep")
    get_system(system).sweep(values, parameter, [])  # checks the parameter name up front
    return SWEEP_BACKENDS[kind](workers, scheduler).run(system, values, parameter, points)
