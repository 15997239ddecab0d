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

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import numpy as np

from vib_twin.calibration.records import RecordModel
from vib_twin.config import ParameterValue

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


@contextmanager
def model_runs(
    records: Sequence[RecordModel], backend: str, jobs: int | None, scheduler: str | None
) -> Iterator[Runs]:
    """``runs(tasks) -> predictions`` on the backend, open for the block."""
    from vib_twin.sweep import SweepBackend, check_backend

    kind, workers = check_backend(backend, jobs, scheduler)
    if kind is SweepBackend.SERIAL:
        yield serial_runs(records)
    elif kind is SweepBackend.PROCESS:
        with _pool(records, workers) as runs:
            yield runs
    else:
        with _dask(records, workers, scheduler) as runs:
            yield runs


@contextmanager
def _pool(records: Sequence[RecordModel], workers: int) -> Iterator[Runs]:
    from vib_twin.sweep import process_pool

    global _RECORDS
    _RECORDS = tuple(records)
    context = multiprocessing.get_context("fork")  # the workers inherit _RECORDS
    try:
        with process_pool(workers, context) as pool:
            yield lambda tasks: pool.map(_run_inherited, tasks, chunksize=1)
    finally:
        _RECORDS = ()


@contextmanager
def _dask(records: Sequence[RecordModel], workers: int, scheduler: str | None) -> Iterator[Runs]:
    from vib_twin.sweep import dask_client

    with dask_client(workers, scheduler) as client:
        shared = client.scatter(list(records), broadcast=True)

        def runs(tasks: list[Task]) -> list[np.ndarray]:
            futures = [client.submit(_run_scattered, shared, t, pure=False) for t in tasks]
            return list(client.gather(futures))

        yield runs


def _run_scattered(records: list[RecordModel], task: Task) -> np.ndarray:
    return run_task(records, task)
