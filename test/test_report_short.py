"""`vib-twin report` / `compare` of short and quiet records (issue 15): every twin gets its
page, panels that cannot be drawn are drawn empty and the page says why, never a traceback,
and a report that fails leaves nothing behind.

The bags: a 3 s cab run over one side's bumps (the issue's bag: its PSD panels crashed on a
log axis), the cab's first second (before the bump: every signal flat), 0.1 s (too short for
ISO 2631-1, which ``analyze`` refuses), a second at 400 Hz, the seat's IMU alone; the
table's first second (its move ends later: ``analyze`` refuses), its IMU alone, a run that
ends before the table settles, the first file of a split run; the yaw test's first second
(shorter than its period: refused) and 0.1 s, and the joint at rest (a scenario starting at
its equilibrium).
"""

from __future__ import annotations

import re
import resource
import subprocess
from html import unescape
from pathlib import Path

import pytest
from conftest import exe, vib_twin

from vib_twin.analysis.report import compare, report

AT_REST = """\
at_rest:
  description: "the joint at its static equilibrium, no force"
  kind: free
  initial: equilibrium
  duration: 0.5
"""
CAB = ["cab_seat", "--scenario", "bumps_one_side_4p4kmh"]
TABLE = ["isolation_table", "--scenario", "lcd_inspection_diagonal", "--set", "rate_hz=500"]
YAW = ["reflexion_joint", "--scenario", "yaw_test"]
SIMULATIONS = {
    "cab_3s": [*CAB, "--duration", "3"],
    "cab_quiet_1s": [*CAB, "--duration", "1"],
    "cab_0.1s": [*CAB, "--duration", "0.1"],
    "cab_400hz_1s": [*CAB, "--duration", "1", "--set", "rate_hz=400"],
    "cab_seat_only": [*CAB, "--duration", "2", "--topics", "/seat/imu", "/vib_twin/config"],
    "cab_whole": [*CAB, "--duration", "8", "--set", "rate_hz=400"],
    "table_1s": [*TABLE, "--duration", "1"],
    "table_imu_only": [*TABLE, "--duration", "1", "--topics", "/table/imu", "/vib_twin/config"],
    "table_unsettled": [*TABLE, "--duration", "9"],
    "table_split": [*TABLE, "--duration", "3", "--max-duration", "1"],
    "table_whole": TABLE,
    "yaw_1s": [*YAW, "--duration", "1"],
    "yaw_0.1s": [*YAW, "--duration", "0.1"],
    "yaw_whole": [*YAW, "--duration", "2.5"],
    "joint_at_rest": ["reflexion_joint", "--scenario", "at_rest"],
}
# what each page must say of the panels it cannot draw (or of the numbers it lacks)
SAYS = {
    "cab_3s": ["record 3 s: too short for a PSD at 0.25 Hz resolution (4 s); one segment"],
    "cab_quiet_1s": [
        "/seat/imu z: all values are zero: nothing on a log axis",
        "cab roll and pitch accelerations are zero",
    ],
    "cab_0.1s": [
        "vib-twin analyze refuses this record, so it has no headline numbers",
        "daily exposure A(8): no ISO 2631-1 metrics: bag",
        "whole-body metrics need at least 1000 samples",
    ],
    # its median step in float seconds gave 399.99999 Hz, below the weighting's 400 Hz
    "cab_400hz_1s": ["record 1 s: too short for a PSD at 0.25 Hz resolution (4 s)"],
    "cab_seat_only": ["cab angular acceleration PSD: no /cab/imu in the bag"],
    "table_1s": [
        "the move ends at 7.4 s, outside the record",
        "one-third-octave velocity: no stage-move end",
    ],
    "table_imu_only": [
        "table translation (from the static equilibrium): no /table/joint_states in the bag",
        "stage setpoint: no /xy_stage/joint_states in the bag",
    ],
    "table_unsettled": ["worst axis, after settling: the table never settles"],
    "yaw_1s": [
        "is not longer than one test period",
        "actuator F_Z: no damage-equivalent range",
    ],
    "yaw_0.1s": ["vib-twin analyze refuses this record"],
    "joint_at_rest": ["ball X displacement PSD: record 0.5 s: too short for a PSD"],
}
WHOLE = {"cab": "cab_whole", "table": "table_whole", "yaw": "yaw_whole", "joint": "yaw_whole"}


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("short_bags")
    scenarios = root / "at_rest.yaml"
    scenarios.write_text(AT_REST)
    for name, args in SIMULATIONS.items():
        extra = ["--set", f"scenarios_file={scenarios}"] if name == "joint_at_rest" else []
        vib_twin("simulate", *args, *extra, "--out", str(root / name))
    return {name: root / name for name in SIMULATIONS}


def page_notes(page: Path) -> str:
    """The page's notes (the run's and each figure's list of what it does not show), as
    text."""
    html = page.read_text(encoding="utf-8")
    notes = re.findall(r'class="note[^"]*">(.*?)</(?:p|ul)>', html, re.S)
    return unescape(re.sub(r"<[^>]+>", " ", " ".join(notes)))


def files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


def test_the_issue_bag_gets_its_report_and_comparison(
    bags: dict[str, Path], tmp_path: Path
) -> None:
    """The installed command on the 3 s one-side bumps bag: exit 0, no traceback, the pages
    and figures in --out and nothing anywhere else."""
    before = files(bags["cab_3s"].parent)
    for verb, args in (
        ("report", [str(bags["cab_3s"])]),
        ("compare", [str(bags["cab_3s"]), str(bags["cab_whole"])]),
    ):
        out = tmp_path / verb
        done = subprocess.run(
            [exe("vib-twin"), verb, *args, "--out", str(out)],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        assert "Traceback" not in done.stderr and done.stderr == "", done.stderr
        written = sorted(p.name for p in out.iterdir())
        assert all(n.endswith((".html", ".png")) for n in written), written
        assert len([n for n in written if n.endswith(".png")]) == 3, written
    assert files(bags["cab_3s"].parent) == before  # no stray PNG beside the bags
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare", "report"]
    assert "too short for a PSD at 0.25 Hz" in page_notes(tmp_path / "compare" / "compare.html")


@pytest.mark.parametrize("name", sorted(SAYS))
def test_every_short_or_quiet_record_gets_its_page_saying_what_it_cannot_draw(
    bags: dict[str, Path], tmp_path: Path, name: str
) -> None:
    written = report([bags[name]], tmp_path / "out")
    assert written.figures, name
    for png in written.figures:
        assert png.stat().st_size > 10_000, png
    assert files(tmp_path) == {*written.figures, *written.pages}
    notes = page_notes(written.main)
    for text in SAYS[name]:
        assert text in notes, f"{name}: {text!r} not in {notes!r}"


# one short record per twin, and one that lacks topics (every record's page: the test above)
@pytest.mark.parametrize("name", ["cab_seat_only", "table_unsettled", "yaw_1s", "joint_at_rest"])
def test_a_short_record_compares_with_a_whole_one_figure_by_figure(
    bags: dict[str, Path], tmp_path: Path, name: str
) -> None:
    whole = WHOLE[name.split("_")[0]]
    if name == "joint_at_rest":  # a free run: its own kind compares with itself
        whole = name
    short = report([bags[name]], tmp_path / "short").figures
    compared = compare(bags[name], bags[whole], tmp_path / "compare")
    assert [p.name for p in compared.figures] == [
        p.name.replace(f"{name}_", "compare_") for p in short
    ]  # every figure overlaid: one layout per twin, whatever the record lacks
    html = compared.main.read_text(encoding="utf-8")
    for png in compared.figures:
        assert f'src="{png.name}"' in html
    if name != "joint_at_rest":
        assert f"A: {name}:" in page_notes(compared.main)


def test_a_split_bag_s_first_file_reports_and_a_later_one_names_the_bag(
    bags: dict[str, Path], tmp_path: Path
) -> None:
    bag = bags["table_split"]
    parts = sorted(bag.glob("*.mcap"))
    assert len(parts) >= 2
    written = report([parts[0]], tmp_path / "first")
    assert "vib-twin analyze refuses this record" in page_notes(written.main)
    done = vib_twin("report", str(parts[1]), "--out", str(tmp_path / "later"), check=False)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert "has no /vib_twin/config topic" in done.stderr
    assert f"a split bag records it in its first file: give the bag {bag}" in done.stderr
    assert not (tmp_path / "later").exists()


def _limited(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


@pytest.mark.parametrize("verb", ["report", "compare"])
def test_a_report_that_fails_part_way_leaves_nothing(
    bags: dict[str, Path], tmp_path: Path, verb: str
) -> None:
    """A file-size limit (as a full disk) lets the first figure through and stops the next:
    exit 1, one line saying nothing was written; --out holds what it held, a new --out is
    not left behind."""
    bag = str(bags["cab_whole"])
    args = [bag] if verb == "report" else [bag, bag]
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    for out, left in ((kept, "is as it was"), (tmp_path / "new" / "dir", "is removed again")):
        done = subprocess.run(
            [exe("vib-twin"), verb, *args, "--out", str(out)],
            capture_output=True,
            text=True,
            timeout=300,
            preexec_fn=lambda: _limited(120_000),
        )
        assert done.returncode == 1, done.stderr
        line = done.stderr
        assert line.count("\n") == 1 and "Traceback" not in line, line
        assert line.startswith(f"vib-twin: error: --out {out}: cannot write the figure ")
        assert "([Errno 27] File too large)" in line
        assert line.rstrip().endswith(f"nothing was written ({out} {left})"), line
    assert sorted(p.name for p in kept.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept"]


def test_a_bad_bag_among_good_ones_writes_nothing(bags: dict[str, Path], tmp_path: Path) -> None:
    stray = tmp_path / "stray.mcap"  # not a bag: refused before any page is drawn
    stray.write_bytes(b"")
    out = tmp_path / "out"
    done = vib_twin("report", str(bags["cab_3s"]), str(stray), "--out", str(out), check=False)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert str(stray) in done.stderr
    assert not out.exists()
