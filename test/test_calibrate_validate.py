"""vib-twin calibrate --validate BAG ...: the twin before and after calibration against a
held-out record (issue 16).

The joint's free response, the cheapest record to fit (0.05 s at 10 kHz): a calibration bag
and a held-out bag of the same hidden seals, each with its own noise seed (10 um / 10 urad of
position noise). The criterion (vib_twin.calibration.validate): every channel's NRMSE at the
stated noise floor (its mean square within 3 sqrt(2 / N) of the floor's, plus 1 % of the
signal in quadrature), every identified mode within max(0.5 %, its 95 % interval). A perfect
model's NRMSE is the floor itself, up to the r.m.s. estimate's scatter (1 / sqrt(2 N) ~ 3 % of
it over 501 samples); the paper's start drifts out of phase with the ringing (its ball-X pole
sqrt(1 / 1.06) - 1 = -2.9 % off) and fails.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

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
