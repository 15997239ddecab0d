"""Shared fixtures: a private ROS 2 graph per test session, paths, process helpers."""

from __future__ import annotations

import contextlib
import io
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

# vib_twin before numpy: its one BLAS thread per process (vib_twin/__init__.py) holds only
# if numpy is not yet loaded; two threads per xdist worker on two busy cores made the
# small SVDs of identify 5x slower
from vib_twin import cli

# isort: split
import numpy as np
import pytest

from vib_twin.models.linear import DiscreteBaseExcitedSystem
from vib_twin.ros_domain import release_domain, reserve_free_domain
from vib_twin.systems.base import load_values
from vib_twin.systems.cab_seat import CabSeatSystem, CabSeatTwin

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


# The first pass's longest files (by their share of a CI run's durations), handed out first:
# pytest-xdist gives each worker the next file in collection order, so a long file left to
# the end would keep one core busy while the other idles.
LONGEST_FIRST = (
    "test_bench.py",
    "test_report_short.py",
    "test_full_disk.py",
    "test_run_limits.py",
    "test_install.py",
    "test_report.py",
    "test_bag_advice.py",
    "test_interrupts.py",
    "test_node_params.py",
    "test_node_help.py",
    "test_lint.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark ``live`` every test that runs ROS 2 nodes over DDS (it takes ``ros_env``).

    scripts/test.sh runs the other tests on both cores at once and the live ones after them,
    one at a time: a live 1 kHz run that asserts no sample lost must not share the machine
    with a second test's work. (test_bench's tiny live figures assert no timing, and run
    with the others.)"""
    for item in items:
        if "ros_env" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.live)
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: order kept


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def ros_env() -> Iterator[dict[str, str]]:
    """Environment for child processes: our executables first, an isolated DDS domain.

    A free ROS domain reserved for this test session (vib_twin.ros_domain: no DDS port of it
    bound on this host, no other run holding it; a user's ROS_DOMAIN_ID is ignored) and
    localhost-only discovery keep a test run from talking to another run, to another test
    session or to a robot on the network.
    """
    yield from _isolated_env()


@pytest.fixture(scope="session")
def refusing_node_env() -> Iterator[dict[str, str]]:
    """``ros_env`` for a node that must refuse its input and exit before it takes part in a
    DDS graph (it sends or awaits nothing): not marked ``live``, so it runs with the other
    tests; its own domain keeps a node that wrongly starts from meeting another test's."""
    yield from _isolated_env()


def _isolated_env() -> Iterator[dict[str, str]]:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    domain = reserve_free_domain()
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    yield env
    release_domain(domain)


EPS = float(np.finfo(np.float64).eps)  # unit roundoff of float64 is EPS / 2


def assert_same_numbers(got: Any, want: Any, what: str, *, rounding: float) -> None:
    """Equal to rounding: every value within ``rounding`` times the largest magnitude in
    ``want``.

    ``rounding`` is the relative rounding bound of the computation compared (see
    :func:`modal_rounding`, :func:`sum_rounding`), not a constant: two routes that differ
    only in the order of their floating-point operations (stepped or modal, one BLAS kernel
    or another, blocks or the whole record) agree to it on any machine.
    """
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, f"{what}: shapes {got.shape} != {want.shape}"
    tolerance = rounding * float(np.max(np.abs(want)))
    worst = float(np.max(np.abs(got - want)))
    assert worst <= tolerance, f"{what}: differs by {worst:.3g} > {tolerance:.3g}"


def assert_within(got: Any, want: Any, bound: Any, what: str) -> None:
    """Elementwise |got - want| <= bound, with ``bound`` (broadcast) derived per element:
    where the bound is 0 (a structural zero, an exact value) the numbers must be equal."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, f"{what}: shapes {got.shape} != {want.shape}"
    off = np.abs(got - want)
    bound = np.broadcast_to(np.asarray(bound, dtype=float), off.shape)
    bad = off > bound
    if np.any(bad):
        i = np.unravel_index(int(np.argmax(np.where(bad, off - bound, -np.inf))), off.shape)
        raise AssertionError(
            f"{what}: {int(np.count_nonzero(bad))} of {off.size} differ by more than their "
            f"bound, e.g. at {tuple(int(k) for k in i)}: {off[i]:.3g} > {bound[i]:.3g}"
        )


def modal_rounding(system: DiscreteBaseExcitedSystem, steps: int) -> float:
    """Relative bound on how far two float64 histories of ``system`` over ``steps`` steps can
    differ: stepped sample by sample, or computed in the eigen-coordinates of its ``phi``, on
    one BLAS kernel or another.

    Each route rounds, per step, about as many times as a step has dot-product terms
    (n = 2 n_dof + 2 n_base: phi x, gamma_0 q, gamma_1 q), each by at most EPS / 2 of the
    state; the eigen-coordinates V (and eig's own backward error) amplify a rounding by up to
    cond(V) = ||V|| ||V^-1||; and a rounding persists, decaying, for the memory of the slowest
    mode, min(steps, 1 / (1 - max|lambda|)) steps (an eigenvalue off by delta drifts the
    phase by k delta lambda^k, which peaks at the same memory). A factor 2 for the modal
    route's extra operations (projections in and out, the complex recursion) and 2 for two
    routes. Outputs are linear (for the cab's IMU angles: smooth) maps of the state,
    compared against their own scale.
    """
    eigenvalues, vectors = np.linalg.eig(system.phi)
    memory = min(float(steps), 1.0 / (1.0 - float(np.max(np.abs(eigenvalues)))))
    terms = int(system.phi.shape[1]) + 2 * int(system.gamma_0.shape[1])
    return 2.0 * terms * EPS * float(np.linalg.cond(vectors)) * memory


def cab_seat_rounding(steps: int, **values: Any) -> float:
    """:func:`modal_rounding` of the cab-seat twin configured by ``values`` (the packaged
    parameters with these set, as ``--set`` does), at its ``rate_hz``."""
    twin = CabSeatTwin(load_values(CabSeatSystem(), None, values))
    return modal_rounding(twin.model.discretize(twin.dt), steps)


def sum_rounding(terms: int, partial_sums: int = 1, pairwise: bool = True) -> float:
    """Relative bound on how far two float64 sums of the same ``terms`` non-negative numbers
    can differ when each is taken as at most ``partial_sums`` sums added one after the other
    (a whole record: 1; blocks of it: their count).

    ``np.sum`` of a contiguous run is pairwise: leaves of up to 128 numbers in 8 running sums
    of 16, added in a tree of 3, and halving above that; so a number passes through at most
    16 + 3 + ceil(log2(terms)) additions, plus one per partial sum, each rounding by at most
    EPS / 2 of the sum (non-negative terms: no cancellation). A reduction along another
    axis, or a running sum, may add one term after the other (``pairwise=False``): up to
    ``terms`` additions. Each sum is within that of the exact one, so the two are within
    twice it.
    """
    additions = 16 + 3 + math.ceil(math.log2(max(terms, 2))) if pairwise else terms
    return (additions + partial_sums) * EPS


def exe(name: str) -> str:
    path = shutil.which(name, path=str(BIN)) or shutil.which(name)
    assert path, f"executable {name} not found next to {sys.executable}"
    return path


def vib_twin(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """``vib-twin ARGS`` in this process: the console script's own ``main``, its stdout, stderr
    and exit status, without ~3 s of imports per call (the installed script is run as a
    process by the tests of exit codes, pipes and signals)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            cli.main(list(args))
            status = 0
        except SystemExit as exc:  # main always ends in sys.exit; argparse errors exit 2
            status = exc.code if isinstance(exc.code, int) else 1
    result = subprocess.CompletedProcess(
        ["vib-twin", *args], status, out.getvalue(), err.getvalue()
    )
    if check:
        assert result.returncode == 0, result.stderr
    return result


def child_pid(parent: int, name: str) -> int:
    """The pid of ``parent``'s child process running the console script ``name``."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(fields[1]) == parent and any(Path(a.decode()).name == name for a in cmdline):
            return int(stat.parent.name)
    raise AssertionError(f"no {name} process under the launcher {parent}")


def stop(*procs: subprocess.Popen[str], timeout: float = 5.0) -> None:
    """SIGINT each process still running (a node's clean stop), SIGKILL after ``timeout``."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


class StderrLines:
    """Collects a process's stderr lines in a thread, so a test can wait for one."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        assert proc.stderr is not None
        self._thread = threading.Thread(target=self._read, args=(proc.stderr,), daemon=True)
        self._thread.start()

    def _read(self, stream: Any) -> None:
        for line in stream:
            self.lines.append(line)

    def wait_for(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            assert time.monotonic() < deadline, f"no {text!r} in {self.lines}"
            time.sleep(0.05)

    def text(self) -> str:
        self._thread.join(timeout=5)
        return "".join(self.lines)
