"""Field bags (issue 16): a record of the twin's topics without /vib_twin/config, as a
measurement on the real machine is. ``analyze``, ``report`` and ``compare`` take the twin
from ``--system`` (run with the schema's defaults) the way ``identify`` does; without it, or
naming another twin than a bag records, one line and exit 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import vib_twin

from vib_twin.systems import get_system

CAB_TOPICS = [t.name for t in get_system("cab_seat").topics() if t.name != "/vib_twin/config"]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The same 1.5 s run, recorded whole and as a field bag (every topic but the config)."""
    root = tmp_path_factory.mktemp("field_bags")
    out = {"field": root / "field", "twin": root / "twin"}
    common = ["simulate", "cab_seat", "--scenario", "broadband_mounts", "--duration", "1.5"]
    vib_twin(*common, "--out", str(out["twin"]))
    vib_twin(*common, "--topics", *CAB_TOPICS, "--out", str(out["field"]))
    return out


def test_analyze_a_field_bag_with_system(bags: dict[str, Path]) -> None:
    field = json.loads(
        vib_twin("analyze", str(bags["field"]), "--system", "cab_seat", "--json").stdout
    )
    twin = json.loads(vib_twin("analyze", str(bags["twin"]), "--json").stdout)
    # the same samples: the same numbers; only what the config recorded is unknown
    assert field["topics"] == twin["topics"]
    assert field["scenario"] == "unknown" and twin["scenario"] == "broadband_mounts"


def test_report_of_a_field_bag_with_system(bags: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "report"
    r = vib_twin("report", str(bags["field"]), "--system", "cab_seat", "--out", str(out))
    page = (out / "field.html").read_text()
    assert "cab_seat" in page and "field record" in page, r.stdout


def test_compare_a_field_bag_with_its_twin_run(bags: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "compare"
    vib_twin(
        "compare", str(bags["field"]), str(bags["twin"]), "--system", "cab_seat", "--out", str(out)
    )
    assert (out / "compare.html").is_file()


@pytest.mark.parametrize(
    ("command", "extra", "fragment"),
    [
        ("analyze", [], "name it with --system"),
        ("report", ["--out", "OUT"], "name its twin with --system"),
        ("compare", ["TWIN", "--out", "OUT"], "name its twin with --system"),
        ("analyze", ["--system", "isolation_table"], "records a cab_seat run"),
    ],
)
def test_without_system_or_with_another_one_line_exit_2(
    bags: dict[str, Path], tmp_path: Path, command: str, extra: list[str], fragment: str
) -> None:
    bag = bags["twin"] if "records" in fragment else bags["field"]
    out = tmp_path / "out"
    args = [str(out) if a == "OUT" else str(bags["twin"]) if a == "TWIN" else a for a in extra]
    r = vib_twin(command, str(bag), *args, check=False)
    assert r.returncode == 2 and r.stdout == "", r
    assert len(r.stderr.strip().splitlines()) == 1 and fragment in r.stderr, r.stderr
    assert not out.exists()
