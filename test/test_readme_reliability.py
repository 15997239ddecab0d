"""The README's reliability table (issue 7): every row names tests, and they exist."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TEST_REF = re.compile(r"`(test_\w+\.py)::(test_\w+)`")


def _rows() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Reliability", 1)[1].split("\n## ", 1)[0]
    return [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]


def test_every_row_of_the_reliability_table_is_a_test_in_the_suite() -> None:
    rows = _rows()[1:]  # the header row names no tests
    assert len(rows) >= 20
    for row in rows:
        refs = TEST_REF.findall(row)
        if "bench --durability" in row:
            continue  # the hour-long run is a benchmark, not a test (the issue says so)
        assert refs, f"row names no test: {row[:80]}"
        for file_name, test_name in refs:
            source = (ROOT / "test" / file_name).read_text(encoding="utf-8")
            assert re.search(rf"^def {test_name}\(", source, re.MULTILINE), (
                f"{file_name}::{test_name} named in the README is not a test"
            )


def _nodes() -> list[str]:
    setup = (ROOT / "setup.py").read_text(encoding="utf-8")
    block = setup.split("NODES = {", 1)[1].split("}", 1)[0]
    return re.findall(r'"(\w+)":', block)


def _runs_a_node(file_name: str, test_name: str, nodes: list[str]) -> bool:
    """The test starts a process (an executable, a launch script) and its module names one
    of ``nodes`` as a string: the executable it runs (directly or from a table of cases)."""
    source = (ROOT / "test" / file_name).read_text(encoding="utf-8")
    body = source.split(f"\ndef {test_name}(", 1)[1]
    body = re.split(r"\n(?:def |@|class )", body, maxsplit=1)[0]
    starts = any(word in body for word in ("exe(", "subprocess", "Popen", "launch/"))
    named = any(f'"{n}"' in source or f"'{n}'" in source for n in nodes)
    return starts and (named or "launch/" in body)


def test_every_row_that_applies_to_nodes_names_a_test_that_runs_one() -> None:
    """A row whose "who" names nodes (or "every node") holds for them: one of its tests
    runs one of those nodes, not only `vib-twin`."""
    nodes = _nodes()
    header, *rows = _rows()
    assert [c.strip() for c in header.strip().strip("|").split("|")][1] == "who"
    for row in rows:
        who = row.strip().strip("|").split("|")[1]
        named = nodes if "every node" in who else [n for n in nodes if f"`{n}" in who]
        if "launch/" in who:
            named = named or nodes
        if not named:
            continue
        refs = TEST_REF.findall(row)
        assert any(_runs_a_node(f, t, named) for f, t in refs), (
            f"no test of this row runs {named}: {row[:100]}"
        )
