"""Child processes of the benchmark: a private ROS domain each run, always reaped.

Every child gets a free ``ROS_DOMAIN_ID`` (vib_twin.ros_domain, reserved while the
:class:`Children` context lasts) and localhost-only discovery, runs in
its own process group, and is stopped (SIGINT, then SIGKILL) when the :class:`Children`
context ends, whatever happened inside. Peak memory comes from ``wait4``'s rusage of that
one child (``ru_maxrss``), so it is the child's own high-water mark.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from vib_twin.ros_domain import release_domain, reserve_free_domain

BIN = Path(sys.executable).parent


class BenchError(RuntimeError):
    """A measurement could not be made; the message says which and why."""


def executable(name: str) -> str:
    path = shutil.which(name, path=str(BIN)) or shutil.which(name)
    if path is None:
        raise BenchError(f"executable {name!r} not found next to {sys.executable} or on PATH")
    return path


def ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@dataclass(frozen=True)
class Finished:
    returncode: int
    wall_s: float
    peak_rss_mb: float
    stdout: str
    stderr: str


class Child:
    """One started process; output goes to files so a chatty child never blocks."""

    def __init__(self, argv: list[str], env: dict[str, str], log_dir: Path, label: str) -> None:
        self.label = label
        self.argv = argv
        self._out = (log_dir / f"{label}.out").open("w+")
        self._err = (log_dir / f"{label}.err").open("w+")
        self.started = time.perf_counter()
        self.proc = subprocess.Popen(
            argv,
            env=env,
            stdout=self._out,
            stderr=self._err,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.result: Finished | None = None

    def poll(self) -> Finished | None:
        """The result if the child has ended (reaped with wait4, for its peak RSS), else
        None; never reaps it without keeping the result (as ``Popen.poll`` would)."""
        if self.result is not None:
            return self.result
        pid, status, usage = os.wait4(self.proc.pid, os.WNOHANG)
        if pid == 0:
            return None
        wall = time.perf_counter() - self.started
        self.proc.returncode = os.waitstatus_to_exitcode(status)
        self.result = Finished(
            self.proc.returncode, wall, usage.ru_maxrss / 1024.0, self.stdout(), self.stderr()
        )
        return self.result

    def wait(self, timeout_s: float) -> Finished:
        """Reap with wait4 (for the child's peak RSS); BenchError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while (result := self.poll()) is None:
            if time.monotonic() > deadline:
                raise BenchError(
                    f"{self.label} ({' '.join(self.argv[:3])} ...) still running after "
                    f"{timeout_s:g} s; last output: {self.tail()}"
                )
            time.sleep(0.005)
        return result

    def stdout(self) -> str:
        self._out.flush()
        self._out.seek(0)
        return self._out.read()

    def stderr(self) -> str:
        self._err.flush()
        self._err.seek(0)
        return self._err.read()

    def tail(self, lines: int = 5) -> str:
        text = (self.stderr() + self.stdout()).strip().splitlines()
        return " | ".join(text[-lines:]) or "(none)"

    def stop(self, grace_s: float = 5.0) -> None:
        """SIGINT the process group (a node's clean stop), SIGKILL after ``grace_s``."""
        if self.poll() is None:
            _signal_group(self.proc.pid, signal.SIGINT)
            try:
                self.wait(grace_s)
            except BenchError:
                _signal_group(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        # anything the child left behind in its group
        _signal_group(self.proc.pid, signal.SIGKILL)
        self._out.close()
        self._err.close()


def _signal_group(pid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


class Children:
    """Starts children in one private ROS domain; stops all of them on exit."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.domain = reserve_free_domain()  # no other run, test or bench figure shares it
        self.env = ros_env(self.domain)
        self.children: list[Child] = []

    def start(self, label: str, argv: list[str]) -> Child:
        child = Child(argv, self.env, self.log_dir, label)
        self.children.append(child)
        return child

    def __enter__(self) -> Children:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for child in reversed(self.children):
            child.stop()
        release_domain(self.domain)  # a long bench would otherwise hold all 101


def run_once(log_dir: Path, label: str, argv: list[str], timeout_s: float) -> Finished:
    """Run one command to its end (private domain); BenchError on a non-zero status."""
    with Children(log_dir) as children:
        child = children.start(label, argv)
        done = child.wait(timeout_s)
    if done.returncode != 0:
        tail = " | ".join((done.stderr + done.stdout).strip().splitlines()[-5:])
        raise BenchError(f"{label} exited with status {done.returncode}: {tail or '(no output)'}")
    return done
