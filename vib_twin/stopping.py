"""SIGINT and SIGTERM: how every ``vib-twin`` verb and every node stops (issue 15).

One process-wide record of the stop (:data:`STOP`), taken one of two ways:

* raising (``vib-twin``, :func:`installed`): the handler raises :class:`Stopped` where the
  program is, so a long computation ends at once; inside :meth:`Stop.held` (a write to a
  bag's files and its ``metadata.yaml``, a rename that must go with another) it is raised
  when the section ends instead, so what is on disk never disagrees with itself. The verb's
  ``main`` turns it into one line and exit status 128 + the signal (130, 143);
* polled (the nodes, :meth:`Stop.install`): the handler only records the signal; the nodes'
  loops poll :attr:`Stop.requested` and finish their bag or their publish queue.

Only the first signal is raised: a second one while the program stops (closing a bag,
stopping workers) is recorded, not raised again, so the stop under way finishes.

Before either, while a console script starts (its imports: rclpy, numpy, a second or so
for a node), a signal ends it at once in one line (:func:`while_starting`, from the
package's ``__init__``): nothing has been made yet, and Python's own handling would print
a traceback of whatever it was importing.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)
# the console scripts (setup.py; test_interrupts.py checks the two lists agree)
PROGRAMS = frozenset(
    {
        "vib-twin",
        "cab_seat_sim",
        "bag_recorder",
        "isolation_table_sim",
        "stage_trajectory",
        "joint_rig_sim",
        "yaw_controller",
        "bag_player",
        "vibration_monitor",
        "modal_tracker",
    }
)


class Stopped(KeyboardInterrupt):
    """A stop asked for by SIGINT or SIGTERM (a KeyboardInterrupt, so ``except Exception``
    never swallows it)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)

    @property
    def status(self) -> int:
        """The exit status a shell reports for the signal: 128 + its number."""
        return 128 + self.signum

    @property
    def why(self) -> str:
        """``interrupted (SIGINT)`` or ``terminated (SIGTERM)``."""
        name = signal.Signals(self.signum).name
        return f"{'interrupted' if self.signum == signal.SIGINT else 'terminated'} ({name})"


class Stop:
    """The process's stop: which signal came (if one did), and whether it is raised."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._raising = False
        self._raised = False
        self._held = 0

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def signal_name(self) -> str:
        return "" if self.signum is None else signal.Signals(self.signum).name

    def stopped(self) -> Stopped | None:
        """The stop as an exception, if a signal came."""
        return None if self.signum is None else Stopped(self.signum)

    def install(self, raising: bool = False) -> dict[int, Any]:
        """Take SIGINT and SIGTERM from now on (main thread only); the handlers they had."""
        self.signum, self._raising, self._raised = None, raising, False
        return {sig: signal.signal(sig, self._handle) for sig in SIGNALS}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        if self._raising and not self._held:
            self._raise()

    def _raise(self) -> None:
        if self.signum is not None and not self._raised:
            self._raised = True
            raise Stopped(self.signum)

    @contextmanager
    def held(self, raise_after: bool = True) -> Iterator[None]:
        """A section a signal does not cut: it is raised once the section has ended
        normally, unless not ``raise_after`` (a section that fails, or one that ends a
        stop already under way, lets its own exception through). The main thread's only:
        another takes no signals."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        self._held += 1
        try:
            yield
        finally:
            self._held -= 1
        if raise_after and self._raising and not self._held:
            self._raise()


STOP = Stop()


@contextmanager
def installed(program: bool = False) -> Iterator[Stop]:
    """SIGINT and SIGTERM raise :class:`Stopped` for the block (:data:`STOP`, raising), the
    earlier handlers back after it; for a ``program``'s main they are ignored after it
    instead: its work is done and its status stands (Python's exit would die of them).
    Nested blocks, or a thread other than the main one (which takes no signals), keep what
    is there."""
    if threading.current_thread() is not threading.main_thread() or STOP._raising:
        yield STOP
        return
    old = STOP.install(raising=True)
    try:
        yield STOP
    finally:
        STOP.signum, STOP._raising = None, False  # no stale stop for what runs next
        for sig, handler in old.items():
            signal.signal(sig, signal.SIG_IGN if program else handler)


@contextmanager
def sigint_for_main_only() -> Iterator[None]:
    """Worker processes (and threads) started in the block never take SIGINT: a Ctrl-C,
    which the terminal sends to every process of the command, is the main process's to
    take (they inherit SIGINT blocked; it then goes to the main thread)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def while_starting() -> None:
    """In a console script of vib_twin (by ``sys.argv[0]``), until its main takes the
    signals: SIGINT or SIGTERM ends it at once, in one line, with status 128 + the signal.
    Anything else importing vib_twin (a test, a notebook) keeps its own handling."""
    name = os.path.basename(sys.argv[0]) if sys.argv else ""
    if name not in PROGRAMS or threading.current_thread() is not threading.main_thread():
        return

    def starting(signum: int, frame: FrameType | None) -> None:
        why = Stopped(signum).why
        os.write(2, f"{name}: {why} while starting; nothing was done\n".encode())
        os._exit(128 + signum)  # nothing to close: no node, bag or output exists yet

    for sig in SIGNALS:
        signal.signal(sig, starting)
