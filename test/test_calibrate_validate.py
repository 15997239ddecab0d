"""vib-twin calibrate --validate BAG ...: the twin before and after calibration against a
held-out record (issue 16).

The joint's free response, the cheapest record to fit (0.05 s at 10 kHz): a calibration bag
and a held-out bag of the same hidden seals, each with its own noise seed (10 um / 10 urad of
position noise). The criterion (vib_twin.calibration.validate): every channel's NRMSE at the
stated noise floor (its mean square within 3 sqrt(2 / N) of the floor's, plus 1 % of the
signal in quadrature), every identified mode within max(0.5 %, its 95 % interval). A perfect
model's NRMSE is the floor itself, up to the r.m.s. estimate's scatter (1 / sqrt(2 N) ~ 3 % of
it over 501 samples); the paper's start drifts out of phase with the ringing (its ball-X pole
sqrt(1 / 1.06) - 1 = -2.9 % off) and fails. ``--report DIR`` shows the same as a page: the
held-out outputs overlaid with the twin before and after, and the NRMSE table.
"""

from __future__ import annotations

import html
import json
import math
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
    where = tmp_path_factory.mktemp("calibrate_validate")
    return free_response(where / "fit", "7"), free_response(where / "held_out", "8")


@pytest.fixture(scope="module")
def validation(bags: tuple[Path, Path]) -> dict[str, Any]:
    fit, held_out = bags
    result = vib_twin("calibrate", "reflexion_joint", "--bag", str(fit), *PARAMS,
                      "--validate", str(held_out), "--bootstrap", "0", "--json")  # fmt: skip
    return dict(json.loads(result.stdout)["validation"])


def test_the_calibrated_twin_passes_and_the_initial_one_fails(
    validation: dict[str, Any], bags: tuple[Path, Path]
) -> None:
    assert validation["pass"] and not validation["pass_before"]
    (bag,) = validation["bags"]
    assert bag["bag"] == str(bags[1])
    for name, c in bag["channels"].items():
        assert c["floor_source"] == "stated sensor noise", name
        assert c["nrmse_after"] <= c["noise_floor"] * (1 + 5 / math.sqrt(2 * 501)), (name, c)
    ringing = bag["channels"]["/rig/joint_states position.ball_x"]
    assert ringing["nrmse_before"] > 1.0 and not ringing["pass_before"]


def test_the_held_out_ball_x_mode_is_identified_and_matched(validation: dict[str, Any]) -> None:
    (bag,) = validation["bags"]
    (mode,) = [m for m in bag["modes"] if 950 < m["identified_hz"] < 1100]
    assert abs(mode["error_percent"]) <= 0.5 and mode["pass"], mode
    assert (
        mode["error_before_percent"] == pytest.approx(100 * (math.sqrt(1 / 1.06) - 1), abs=0.5)
        and not mode["pass_before"]
    )


def test_the_text_says_the_verdicts(validation: dict[str, Any], bags: tuple[Path, Path]) -> None:
    from vib_twin.calibration.validate import validation_text

    text = validation_text(validation)  # what the command prints under the fit's lines
    assert f"{bags[1]}: pass (before calibration: fail)" in text
    assert text.endswith("validation: pass")


def test_a_held_out_bag_without_the_outputs_is_refused_before_the_fit(
    bags: tuple[Path, Path], tmp_path: Path
) -> None:
    wrench = tmp_path / "wrench_only"
    vib_twin("simulate", "reflexion_joint", "--scenario", "forced_fx", "--duration", "0.002",
             "--topics", "/rig/actuator_wrench", "/vib_twin/config",
             "--out", str(wrench))  # fmt: skip
    out = tmp_path / "calibrated.yaml"
    result = vib_twin("calibrate", "reflexion_joint", "--bag", str(bags[0]), *PARAMS,
                      "--validate", str(wrench), "--out", str(out), check=False)  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "/rig/joint_states" in result.stderr
    assert not out.exists()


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
