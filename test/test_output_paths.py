"""Output paths (issue 15): every verb and node that writes refuses, before any work, a path
where it cannot write (``/proc``, a file as parent, an existing file where a directory is
needed, no permission) in one line naming the option and the path, exit 2, nothing written;
a write that fails part-way (a file-size limit, as a full disk) is exit 1, one line saying
what was left: nothing.

One check does it all (``vib_twin.output_path``); these tests drive each verb through it.
``/sys`` refuses a directory even to root (EPERM), so the "no permission" row runs as root
too; a directory without write permission (chmod) only refuses other users.
"""

from __future__ import annotations

import os
import resource
import subprocess
from pathlib import Path

import pytest
from conftest import exe, vib_twin

DIRECTORY_VERBS = {  # verb: (the command before the path, the name its message gives)
    "simulate": (["simulate", "cab_seat", "--scenario", "flat_6kmh", "--out"], "output bag"),
    "report": (["report", "{bag}", "--out"], "--out"),
    "compare": (["compare", "{bag}", "{bag}", "--out"], "--out"),
    "export": (["export", "{bag}", "--format", "csv", "--out"], "--out"),
}  # fmt: skip
FILE_VERBS = {
    "bench": (["bench", "--tiny", "--only", "analyze", "--json"], "--json", ".json"),
    "restoring-moment": (["restoring-moment", "--plot"], "--plot", ".png"),
}
NOT_ROOT = pytest.mark.skipif(os.geteuid() == 0, reason="root writes into any directory")


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bags") / "cab"
    vib_twin("simulate", "cab_seat", "--scenario", "flat_6kmh", "--duration", "1",
             "--set", "rate_hz=400", "--out", str(path))  # fmt: skip
    return path


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def refused(args: list[str], where: Path) -> str:
    """The one line of a refusal (exit 2) that wrote nothing under ``where``."""
    before = tree(where)
    done = vib_twin(*args, check=False)
    assert done.returncode == 2, (args, done.stderr)
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert tree(where) == before
    return done.stderr.rstrip("\n")


def bad_paths(tmp: Path) -> dict[str, tuple[Path, str, str]]:
    """case: (path, what a directory's message says, what a file's says)."""
    afile = tmp / "afile"
    afile.write_text("mine")
    return {
        "proc": (
            Path("/proc/vib_twin_x"),
            "cannot create a directory there ([Errno 2] No such file or directory)",
            "cannot create a file there ([Errno 2] No such file or directory)",
        ),
        "file_as_parent": (
            afile / "x",
            f"{afile} is a file, not a directory",
            f"{afile} is a file, not a directory",
        ),
        "sysfs": (
            Path("/sys/vib_twin_x"),
            "cannot create a directory there ([Errno 1] Operation not permitted)",
            "cannot create a file there ([Errno 1] Operation not permitted)",
        ),
    }


@pytest.mark.parametrize("case", ["proc", "file_as_parent", "sysfs"])
@pytest.mark.parametrize("verb", sorted(DIRECTORY_VERBS))
def test_a_directory_that_cannot_be_made_is_refused_in_one_line(
    bag: Path, tmp_path: Path, verb: str, case: str
) -> None:
    if case == "sysfs" and not Path("/sys").is_dir():
        pytest.skip("no /sys on this system")
    path, says, _ = bad_paths(tmp_path)[case]
    head, name = DIRECTORY_VERBS[verb]
    args = [a.format(bag=bag) for a in head] + [str(path)]
    assert refused(args, tmp_path) == f"vib-twin: error: {name} {path}: {says}"


@pytest.mark.parametrize("case", ["proc", "file_as_parent", "sysfs"])
@pytest.mark.parametrize("verb", sorted(FILE_VERBS))
def test_a_file_that_cannot_be_made_is_refused_in_one_line(
    tmp_path: Path, verb: str, case: str
) -> None:
    if case == "sysfs" and not Path("/sys").is_dir():
        pytest.skip("no /sys on this system")
    path, _, says = bad_paths(tmp_path)[case]
    head, name, suffix = FILE_VERBS[verb]
    path = path.with_name(path.name + suffix)
    assert refused([*head, str(path)], tmp_path) == f"vib-twin: error: {name} {path}: {says}"


@pytest.mark.parametrize("verb", ["report", "compare", "export"])
def test_an_existing_file_where_a_directory_is_needed_is_refused(
    bag: Path, tmp_path: Path, verb: str
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("mine")
    head, name = DIRECTORY_VERBS[verb]
    args = [a.format(bag=bag) for a in head] + [str(afile)]
    line = refused(args, tmp_path)
    assert line == f"vib-twin: error: {name} {afile}: exists and is not a directory"


def test_export_to_proc_is_refused_by_the_installed_command(bag: Path) -> None:
    """The issue's case, as a user runs it: a FileNotFoundError traceback before."""
    done = subprocess.run(
        [exe("vib-twin"), "export", str(bag), "--format", "csv", "--out", "/proc/x"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr == (
        "vib-twin: error: --out /proc/x: cannot create a directory there "
        "([Errno 2] No such file or directory)\n"
    )


@NOT_ROOT
@pytest.mark.parametrize("verb", sorted(DIRECTORY_VERBS))
def test_a_read_only_directory_is_refused(bag: Path, tmp_path: Path, verb: str) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        head, name = DIRECTORY_VERBS[verb]
        path = locked / "x"
        args = [a.format(bag=bag) for a in head] + [str(path)]
        line = refused(args, tmp_path)
        assert line == (
            f"vib-twin: error: {name} {path}: cannot create a directory there "
            "([Errno 13] Permission denied)"
        )
        # a directory that exists but cannot be written into (report, export write in it)
        if verb in ("report", "export"):
            args[-1] = str(locked)
            assert refused(args, tmp_path) == (
                f"vib-twin: error: --out {locked}: cannot write into this directory "
                "([Errno 13] Permission denied)"
            )
    finally:
        locked.chmod(0o755)


@NOT_ROOT
def test_reindex_of_a_bag_it_cannot_write_into_is_refused_before_reading_it(
    bag: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "bag"
    copy.mkdir()
    for f in bag.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    copy.chmod(0o555)
    try:
        line = refused(["bag", "reindex", str(copy)], tmp_path)
    finally:
        copy.chmod(0o755)
    assert line == (
        f"vib-twin: error: bag {copy}: cannot write into this directory "
        "([Errno 13] Permission denied)"
    )


def test_the_recorder_refuses_the_same_paths_in_the_same_words(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """bag_recorder -o, as a node: one line, exit 2, before it subscribes to anything."""
    for path, says, _ in list(bad_paths(tmp_path).values())[:2]:
        done = subprocess.run(
            [exe("bag_recorder"), "-o", str(path), "/seat/imu"],
            capture_output=True,
            text=True,
            env=ros_env,
            timeout=60,
        )
        assert done.returncode == 2, done.stderr
        assert done.stderr == f"error: output bag {path}: {says}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))


def test_export_on_a_full_disk_keeps_the_tables_it_had(bag: Path, tmp_path: Path) -> None:
    """A file-size limit (as a full disk) stops the second table: exit 1, one line; the
    tables --force was to replace are the old ones still, no new one is left."""
    out = tmp_path / "tables"
    vib_twin("export", str(bag), "--topics", "/clock", "/seat/imu", "--out", str(out))
    before = tree(out)
    done = subprocess.run(
        [exe("vib-twin"), "export", str(bag), "--topics", "/clock", "/seat/imu", "/cab/imu",
         "--out", str(out), "--force"],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_limited,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert done.stderr == (
        f"vib-twin: error: --out {out}: cannot write seat__imu.csv ([Errno 27] File too "
        f"large); nothing was written ({out} is as it was)\n"
    )
    assert tree(out) == before
    assert sorted(p.name for p in out.iterdir()) == ["clock.csv", "seat__imu.csv"]


def test_a_report_into_its_own_directory_replaces_its_files(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    (tmp_path / "out").mkdir()
    (out / "notes.txt").write_text("mine")
    for _ in range(2):
        vib_twin("report", str(bag), "--out", str(out))
    names = sorted(p.name for p in out.iterdir())
    assert names == ["cab.html", "cab_exposure.png", "cab_psd.png", "cab_time.png", "notes.txt"]
