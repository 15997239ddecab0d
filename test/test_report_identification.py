"""The report's identification section (issue 16): the modes ``vib-twin identify`` finds in a
noisy broadband cab bag, drawn (stabilisation diagram, FRFs, coherence) and tabled against the
model's poles; a record too short for the identification gets the section saying why.

The bag: 12 s of the cab on independent broadband motion at its four mounts with the IMUs'
stated noise (``noise_seed``), long enough for the default band's 28 block rows (8.4 s).
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from conftest import vib_twin

from vib_twin.analysis.report import report

TOPICS = ("--topics", "/cab/imu", "/seat/imu", "/cab/mounts", "/vib_twin/config")


def _bag(root: Path, seconds: float) -> Path:
    out = root / f"cab_{seconds:g}s"
    vib_twin(
        "simulate", "cab_seat", "--scenario", "broadband_mounts", "--duration", str(seconds),
        "--set", "noise_seed=11", "--out", str(out), *TOPICS,
    )  # fmt: skip
    return out


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _bag(tmp_path_factory.mktemp("ident"), 12.0)


def _section(page: Path) -> str:
    text = page.read_text(encoding="utf-8")
    start = text.index('<h2 id="identification">')
    return text[start : text.index("<h2>", start + 1)]


def _rows(section: str) -> list[list[str]]:
    body = section[section.index("<tbody>") : section.index("</tbody>")]
    return [
        [html.unescape(c) for c in re.findall(r"<td>(.*?)</td>", row)]
        for row in re.findall(r"<tr>(.*?)</tr>", body)
    ]


def test_the_page_shows_identify_s_modes_against_the_model_s(
    long_bag: Path, tmp_path: Path
) -> None:
    written = report([long_bag], tmp_path / "out")
    section = _section(written.main)
    png = tmp_path / "out" / "cab_12s_identification.png"
    assert png in written.figures and f'src="{png.name}"' in section
    pixels = matplotlib.image.imread(png)
    assert pixels.shape[0] >= 800 and float(np.std(pixels[..., :3])) > 0.05  # three panels
    assert "covariance SSI, input-output" in section  # /cab/mounts recorded: FRFs, coherence
    rows = _rows(section)
    doc = json.loads(vib_twin("identify", str(long_bag), "--json").stdout)
    # the same modes as the command's, to the table's 4 decimals (the command streams the
    # bag: the same sums to rounding)
    assert [float(r[1]) for r in rows] == pytest.approx(
        [m["frequency_hz"] for m in doc["modes"]], abs=5.1e-5
    )
    by_dof = {r[5]: r for r in rows}
    # roll, pitch, heave are well excited (the seat's zeta 0.70 needs minutes: B7)
    assert {"cab_roll", "cab_pitch", "cab_z"} <= set(by_dof)
    for dof in ("cab_roll", "cab_pitch", "cab_z"):
        r = by_dof[dof]
        f, sigma, model = float(r[1]), float(r[2]), float(r[6])
        # against the model's |s| (an independent eigen-solution): 4 sigma and the
        # identification's own bias at this rate (B7: <= 0.05 % of f)
        assert abs(f - model) < 4 * sigma + 5e-4 * model, r
        assert float(r[9]) > 0.9, r  # MAC with the model's shape at the same sensors


def test_a_record_too_short_gets_the_section_saying_why(tmp_path: Path) -> None:
    bag = _bag(tmp_path, 3.0)
    written = report([bag], tmp_path / "out")
    section = _section(written.main)
    assert "no identification: the record (3" in section and "too short" in section
    assert "it needs at least 8.4 s" in section
    assert not any("identification" in p.name for p in written.figures)
