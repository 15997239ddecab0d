"""Where the time-history fit's model runs go: ``--backend serial|process|dask``, the
backends of ``sweep`` held open for the whole fit.

A fit asks for a few model runs at a time (the Jacobian's 2n parameter vectors times the
records) some tens of times; the sweep's backends start a pool (or a Dask cluster) per call,
which costs more than the runs (a LocalCluster ~6 s). Here the pool or cluster starts once;
the records go to each worker once (a forked pool inherits them, Dask scatters them), the
tasks carry only (record index, parameter set). The stop handling is sweep's: workers never
take SIGINT, a pool worker dies of SIGTERM, a cluster is closed quietly.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from vib_twin.calibration.records import RecordModel
from vib_twin.config import ParameterValue
from vib_twin.errors import ConfigError
from vib_twin.stopping import sigint_for_main_only

Task = tuple[int, dict[str, ParameterValue]]  # (record index, whole parameter set)
Runs = Callable[[list[Task]], list[np.ndarray]]

_RECORDS: tuple[RecordModel, ...] = ()  # a forked pool worker's records (inherited)


def run_task(records: Sequence[RecordModel], task: Task) -> np.ndarray:
    index, values = task
    return records[index].predict(values)


def _run_inherited(task: Task) -> np.ndarray:
    return run_task(_RECORDS, task)


def serial_runs(records: Sequence[RecordModel]) -> Runs:
    return lambda tasks: [run_task(records, t) for t in tasks]


def check_backend(backend: str, jobs: int | None, scheduler: str | None) -> tuple[str, int]:
    """(backend, workers); ConfigError naming the option for a bad one."""
    from vib_twin.sweep import SweepBackend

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
    return kind.value, workers


@contextmanager
def model_runs(
    records: Sequence[RecordModel], backend: str, jobs: int | None, scheduler: str | None
) -> Iterator[Runs]:
    """``runs(tasks) -> predictions`` on the backend, open for the block."""
    kind, workers = check_backend(backend, jobs, scheduler)
    if kind == "serial":
        yield serial_runs(records)
    elif kind == "process":
        with _pool(records, workers) as runs:
            yield runs
    else:
        with _dask(records, workers, scheduler) as runs:
            yield runs


@contextmanager
def _pool(records: Sequence[RecordModel], workers: int) -> Iterator[Runs]:
    from vib_twin.sweep import _dies_of_sigterm

    global _RECORDS
    _RECORDS = tuple(records)
    context = multiprocessing.get_context("fork")  # the workers inherit _RECORDS
    try:
        with sigint_for_main_only():
            pool = context.Pool(workers, _dies_of_sigterm)
        with pool:  # terminated as the block ends, by a stop or an error too
            yield lambda tasks: pool.map(_run_inherited, tasks, chunksize=1)
    finally:
        _RECORDS = ()


@contextmanager
def _dask(records: Sequence[RecordModel], workers: int, scheduler: str | None) -> Iterator[Runs]:
    from distributed import Client, LocalCluster

    from vib_twin.sweep import _close_quietly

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
                        silence_logs=logging.CRITICAL,
                    )
                client = Client(cluster)
        except OSError as exc:
            raise ConfigError(
                f"--scheduler {scheduler!r}: cannot reach the Dask scheduler ({exc})"
            ) from None
        shared = client.scatter(list(records), broadcast=True)

        def runs(tasks: list[Task]) -> list[np.ndarray]:
            futures = [client.submit(_run_scattered, shared, t, pure=False) for t in tasks]
            return list(client.gather(futures))

        yield runs
    except BaseException:
        for name in ("distributed", "asyncio", "tornado"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
        _close_quietly(client, cluster)
        raise
    client.close()
    if cluster is not None:
        cluster.close()


def _run_scattered(records: list[RecordModel], task: Task) -> np.ndarray:
    return run_task(records, task)
