"""Output paths of every verb and node that writes, checked one way before any work.

A path that cannot be written (its parent missing or a file, no permission, a read-only
filesystem, ``/proc``) is bad input: :class:`OutputPathError`, one line, exit 2, nothing
written. Whether a directory can be made is found by making one (a probe, removed at once):
permission bits say nothing of ``/proc`` or of a read-only mount, and nothing to root.

Writing that fails part-way (a full disk, a file-size limit) is a fault, not bad input:
:class:`OutputWriteError`, exit 1. :func:`staged_directory` writes a verb's files beside
their place and moves them in only once all are written, so a failure leaves nothing.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from vib_twin.errors import VibTwinError
from vib_twin.stopping import STOP

STAGE_PREFIX = ".vib_twin_writing_"


class OutputPathError(VibTwinError):
    """An output path that cannot be written; the message names the option and the path."""


class OutputWriteError(VibTwinError):
    """Writing stopped part-way (no space, an I/O error); the message says what was left."""


def os_reason(exc: OSError) -> str:
    """``[Errno 2] No such file or directory``: the OS error without the file it names
    (a probe's name, or a staging path the user never gave)."""
    if exc.errno is None:
        return str(exc)
    return f"[Errno {exc.errno}] {exc.strerror}"


def _existing_ancestor(path: Path) -> Path:
    """The nearest parent of ``path`` that exists, as the user wrote it ('.' last)."""
    for parent in path.parents:
        if parent.exists() or parent.is_symlink():
            return parent
    return Path(".")


def _probe(directory: Path) -> OSError | None:
    """Make and remove a directory in ``directory``: the OS's own answer to "can I"."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".vib_twin_probe_", dir=directory))
    except OSError as exc:
        return exc
    return None


def check_directory(path: Path, name: str) -> None:
    """Refuse ``path`` as a directory to create or to write into (``name``: the option
    or what it is, e.g. ``--out``, ``output bag``); OutputPathError if it cannot be."""
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise OutputPathError(f"{name} {path}: a symbolic link to nothing")
    if path.exists():
        if not path.is_dir():
            raise OutputPathError(f"{name} {path}: exists and is not a directory")
        failed = _probe(path)
        if failed is not None:
            raise OutputPathError(
                f"{name} {path}: cannot write into this directory ({os_reason(failed)})"
            )
        return
    ancestor = _existing_ancestor(path)
    if not ancestor.is_dir():
        raise OutputPathError(f"{name} {path}: {ancestor} is a file, not a directory")
    failed = _probe(ancestor)
    if failed is not None:
        raise OutputPathError(
            f"{name} {path}: cannot create a directory there ({os_reason(failed)})"
        )


def check_file(path: Path, name: str) -> None:
    """Refuse ``path`` as a file to create or replace; OutputPathError if it cannot be."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{name} {path}: is a directory; give a file name")
    parent = path.absolute().parent
    if not parent.is_dir():
        where = _existing_ancestor(path)
        what = "is a file, not a directory" if where.exists() and not where.is_dir() else ""
        raise OutputPathError(
            f"{name} {path}: "
            + (f"{where} {what}" if what else f"no directory {parent} to write it in")
        )
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{name} {path}: the file cannot be replaced (not writable)")
    failed = _probe(parent)
    if failed is not None:
        raise OutputPathError(f"{name} {path}: cannot create a file there ({os_reason(failed)})")


@contextmanager
def staged_directory(out: Path, name: str) -> Iterator[Path]:
    """A directory (hidden, inside ``out``) to write the new files into; once the block
    succeeded they replace their namesakes in ``out``. If it fails, what it wrote is
    removed and so is ``out`` if it was made here: ``out`` is as it was. An OSError in the
    block becomes OutputWriteError (exit 1) saying so."""
    out = Path(out)
    check_directory(out, name)
    made = [p for p in (out.absolute(), *out.absolute().parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=out))
    except OSError as exc:
        _remove_made(made)
        raise OutputPathError(f"{name} {out}: cannot create it ({os_reason(exc)})") from None
    try:
        yield stage
    except BaseException as exc:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_made(made)
        left = "is removed again" if made else "is as it was"
        if isinstance(exc, OSError | OutputWriteError):
            why = f"writing failed ({os_reason(exc)})" if isinstance(exc, OSError) else str(exc)
            raise OutputWriteError(
                f"{name} {out}: {why}; nothing was written ({out} {left})"
            ) from None
        if isinstance(exc, KeyboardInterrupt) or STOP.requested:  # a signal: say so
            exc.add_note(f"{name} {out}: nothing was written ({out} {left})")
        raise
    with STOP.held():  # all the files or none: a signal waits until they are in place
        try:
            _move_in(stage, out, name)
        finally:
            shutil.rmtree(stage, ignore_errors=True)


def _move_in(stage: Path, out: Path, name: str) -> None:
    files = sorted(stage.iterdir())
    for moved, file in enumerate(files):
        try:
            os.replace(file, out / file.name)
        except OSError as exc:
            raise OutputWriteError(
                f"{name} {out}: cannot move {file.name} into place ({os_reason(exc)}); "
                f"{moved} of the {len(files)} files are in {out}, the rest removed"
            ) from None


def _remove_made(made: list[Path]) -> None:
    """Remove the directories made for ``out`` (deepest first), if they are empty."""
    for path in made:
        try:
            path.rmdir()
        except OSError:
            return
