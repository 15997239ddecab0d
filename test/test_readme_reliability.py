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
