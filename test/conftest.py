"""Shared fixtures: a private ROS 2 graph per test session, paths, process helpers."""

from __future__ import annotations

import contextlib
import io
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

import numpy as np
import pytest

from vib_twin import cli
from vib_twin.ros_domain import release_domain, reserve_free_domain

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark ``live`` every test that runs ROS 2 nodes over DDS (it takes ``ros_env``).

    scripts/test.sh runs the other tests on both cores at once and the live ones after them,
    one at a time: a live 1 kHz run that asserts no sample lost must not share the machine
    with a second test's work. (test_bench's tiny live figures assert no timing, and run
    with the others.)"""
    for item in items:
        if "ros_env" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.live)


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
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    domain = reserve_free_domain()
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    yield env
    release_domain(domain)


def assert_same_numbers(got: Any, want: Any, what: str, scale: float = 1e-12) -> None:
    """Equal to rounding: every value within ``scale`` of the largest magnitude in ``want``.

    A run stepped sample by sample and one computed over the whole history (modal
    coordinates, matrix products) give the same numbers up to floating-point rounding, not
    the same bits; 1e-12 of the signal's scale is ~1e4 ulp, far below anything physical.
    """
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, f"{what}: shapes {got.shape} != {want.shape}"
    tolerance = scale * float(np.max(np.abs(want)))
    worst = float(np.max(np.abs(got - want)))
    assert worst <= tolerance, f"{what}: differs by {worst:.3g} > {tolerance:.3g}"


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
