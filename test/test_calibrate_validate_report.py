"""``vib-twin calibrate --validate BAG --report DIR`` (issue 16): the held-out record's
outputs overlaid with the twin before and after calibration, and the NRMSE table, as a page.

The joint's free response (the cheapest record to fit, as test_calibrate_validate): the seals
hidden in the bags, the fit started from the paper's values. The page shows what the
``validation`` document says; the overlay's lines are the record's and the twin's at the
initial and at the fitted parameters.
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest
from conftest import vib_twin

HIDDEN = ("--set", "seal_modulus=2.12e11", "--set", "loss_factor=0.013")
PARAMS = ("--param", "seal_modulus", "--param", "loss_factor")


def free_response(path: Path, seed: str) -> Path:
    vib_twin("simulate", "reflexion_joint", "--scenario", "free_response", "--duration", "0.05",
             "--set", "position_noise=1e-5", "--noise-seed", seed, *HIDDEN,
             "--out", str(path))  # fmt: skip
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    where = tmp_path_factory.mktemp("validate_report")
    return free_response(where / "fit", "7"), free_response(where / "held_out", "8")


def _calibrate(bags: tuple[Path, Path], *extra: str, check: bool = True) -> Any:
    return vib_twin("calibrate", "reflexion_joint", "--bag", str(bags[0]), *PARAMS,
                    "--bootstrap", "0", *extra, check=check)  # fmt: skip


def test_the_page_overlays_the_held_out_record_and_tables_its_nrmse(
    bags: tuple[Path, Path], tmp_path: Path
) -> None:
    out = tmp_path / "page"
    done = _calibrate(bags, "--validate", str(bags[1]), "--report", str(out), "--json")
    validation = json.loads(done.stdout)["validation"]
    assert validation["report"] == str(out / "validation.html")
    assert sorted(p.name for p in out.iterdir()) == ["validation.html", "validation_held_out.png"]
    pixels = matplotlib.image.imread(out / "validation_held_out.png")
    assert pixels.shape[0] >= 1000 and float(np.std(pixels[..., :3])) > 0.05  # 4 panels
    text = (out / "validation.html").read_text(encoding="utf-8")
    assert 'src="validation_held_out.png"' in text
    body = text[text.index('<table class="nrmse">') :]
    body = body[body.index("<tbody>") : body.index("</table>")]
    rows = {
        html.unescape(r[0]): r
        for r in (re.findall(r"<td>(.*?)</td>", row) for row in re.findall(r"<tr>(.*?)</tr>", body))
    }
    (bag,) = validation["bags"]
    assert set(rows) == set(bag["channels"])
    for name, c in bag["channels"].items():  # the document's numbers, to the page's 4 decimals
        assert float(rows[name][1]) == pytest.approx(c["nrmse_before"], abs=5.1e-5)
        assert float(rows[name][2]) == pytest.approx(c["nrmse_after"], abs=5.1e-5)
        assert rows[name][6] == ("pass" if c["pass"] else "FAIL")
    # the paper's seals ring out of phase with the record (ball-X pole -3 %), the fitted
    # ones at the noise floor
    ringing = rows["/rig/joint_states position.ball_x"]
    assert float(ringing[1]) > 1.0 > 0.2 > float(ringing[2])
    assert "pass (before calibration: FAIL)" in text


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        ((), "--report {dir}: the page of --validate's held-out bags; give --validate BAG"),
        (("--validate", "{held}"), "--report {dir}: exists and is not a directory"),
    ],
)
def test_a_report_without_held_out_bags_or_a_directory_is_refused_before_the_fit(
    bags: tuple[Path, Path], tmp_path: Path, extra: tuple[str, ...], says: str
) -> None:
    target = tmp_path / "target"
    if extra:
        target.write_text("a file\n", encoding="utf-8")
    args = [a.format(held=bags[1]) for a in extra]
    done = _calibrate(bags, *args, "--report", str(target), "--out", str(tmp_path / "p.yaml"),
                      check=False)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [f"vib-twin: error: {says.format(dir=target)}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == (["target"] if extra else [])
