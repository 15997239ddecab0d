"""vib-twin calibrate reflexion_joint --bag: the seals from a free response (issue 16).

The measurement is the model's own: ``simulate --scenario free_response`` with a hidden seal
modulus and loss factor and white position noise (``position_noise``, 10 um / 10 urad, ~4 %
of the ball's 0.23 mm ringing). The fit starts from the paper's values (6 % and 30 % off) and
reads 0.05 s of the 10 kHz record (50 periods of the ~1 kHz ball-X mode, before the slider's
first stop contact at ~0.096 s). It must return to the hidden values within a few % (the
modulus) and ~10 % (the loss factor), the error within 3 of the stated standard deviations
(the 95 % interval's half-width / 1.96; a 0.3 % event for an honest interval).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import vib_twin

PAPER = {"seal_modulus": 2.0e11, "loss_factor": 0.01}
HIDDEN = {"seal_modulus": 2.12e11, "loss_factor": 0.013}
NOISE = ("--set", "position_noise=1e-5", "--noise-seed", "7")
PARAMS = ("--param", "seal_modulus", "--param", "loss_factor")


@pytest.fixture(scope="module")
def joint_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("calibrate_joint") / "free"
    sets = [a for k, v in HIDDEN.items() for a in ("--set", f"{k}={v!r}")]
    vib_twin("simulate", "reflexion_joint", "--scenario", "free_response", "--duration", "0.05",
             *NOISE, *sets, "--out", str(bag))  # fmt: skip
    return bag


@pytest.fixture(scope="module")
def joint_fit(joint_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("calibrate_joint_out") / "joint.yaml"
    result = vib_twin("calibrate", "reflexion_joint", "--bag", str(joint_bag), *PARAMS,
                      "--out", str(out), "--json")  # fmt: skip
    return {"doc": json.loads(result.stdout), "out": out}


def test_seals_are_recovered_from_a_noisy_free_response(joint_fit: dict[str, Any]) -> None:
    doc = joint_fit["doc"]
    bounds = {"seal_modulus": 0.02, "loss_factor": 0.10}
    for p in doc["parameters"]:
        name = p["name"]
        assert p["initial"] == PAPER[name]
        truth = HIDDEN[name] / PAPER[name]
        assert abs(p["factor"] / truth - 1.0) < bounds[name], p
        lo, hi = p["factor_ci95"]
        sd = math.log(hi / lo) / (2 * 1.959963984540054)
        assert abs(math.log(p["factor"] / truth)) < 3 * sd, p
    # ball_z, yaw and roll do not move in the symmetric free response: not fitted
    assert set(doc["fit"]["nrmse"]) == {
        f"/rig/joint_states position.{j}" for j in ("ball_x", "ball_y", "slider_x", "pitch")
    }
    # the ringing channel: the fit leaves the sensor noise, 10 um of its ~74 um r.m.s. about
    # the mean (0.135); the paper's start drifts out of phase (more than the signal itself)
    ball_x = "/rig/joint_states position.ball_x"
    assert doc["fit"]["nrmse_initial"][ball_x] > 1.0
    assert doc["fit"]["nrmse"][ball_x] < 0.2


def test_the_calibrated_params_file_has_the_hidden_ball_x_mode(
    joint_fit: dict[str, Any],
) -> None:
    """An independent route: the poles of the written params file against the hidden twin's
    (|s| of ball X goes as sqrt(seal modulus): the fit's ~1e-4 error, halved)."""
    out = joint_fit["out"]
    params = yaml.safe_load(out.read_text())["joint_rig_sim"]["ros__parameters"]
    assert params["seal_modulus"] == pytest.approx(joint_fit["doc"]["parameters"][0]["value"])
    sets = [a for k, v in HIDDEN.items() for a in ("--set", f"{k}={v!r}")]
    hidden = json.loads(vib_twin("modes", "reflexion_joint", *sets, "--json").stdout)
    fitted = json.loads(vib_twin("modes", "reflexion_joint", "--config", str(out), "--json").stdout)

    def ball_x(doc: dict[str, Any]) -> dict[str, float]:
        (m,) = [m for m in doc["modes"] if m["kind"] == "oscillatory" and m["dominant"] == "ball_x"]
        return dict(m)

    h, f = ball_x(hidden), ball_x(fitted)
    assert f["frequency_hz"] == pytest.approx(h["frequency_hz"], rel=1e-3)
    assert f["damping_ratio"] == pytest.approx(h["damping_ratio"], rel=0.1)


def _refused(result: Any, *fragments: str) -> None:
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    for fragment in fragments:
        assert fragment in result.stderr, result.stderr


def test_a_field_bag_runs_the_scenario_it_is_told(tmp_path: Path) -> None:
    """No /vib_twin/config: the scenario is the command's (the default, the yaw test, is
    refused, naming the way out), and nothing is written."""
    bag = tmp_path / "field"
    vib_twin("simulate", "reflexion_joint", "--scenario", "free_response", "--duration", "0.005",
             "--topics", "/rig/joint_states", "--out", str(bag))  # fmt: skip
    out = tmp_path / "p.yaml"
    result = vib_twin("calibrate", "reflexion_joint", "--bag", str(bag), "--param",
                      "seal_modulus", "--out", str(out), check=False)  # fmt: skip
    _refused(result, "yaw_test", "--set scenario=free_response")
    assert not out.exists()


def test_a_bag_without_joint_positions_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / "wrench_only"
    vib_twin("simulate", "reflexion_joint", "--scenario", "forced_fx", "--duration", "0.002",
             "--topics", "/rig/actuator_wrench", "/vib_twin/config", "--out", str(bag))  # fmt: skip
    result = vib_twin("calibrate", "reflexion_joint", "--bag", str(bag), "--param",
                      "seal_modulus", check=False)  # fmt: skip
    _refused(result, "/rig/joint_states")


def test_a_recorded_force_other_than_the_scenarios_is_refused(tmp_path: Path) -> None:
    """The compiled model is driven by the scenario's harmonic force: a field bag's recorded
    /rig/actuator_wrench (here F_X of forced_fx) must be it (told: forced_fz's F_Z)."""
    bag = tmp_path / "fx"
    vib_twin("simulate", "reflexion_joint", "--scenario", "forced_fx", "--duration", "0.005",
             "--topics", "/rig/joint_states", "/rig/actuator_wrench",
             "--out", str(bag))  # fmt: skip
    result = vib_twin("calibrate", "reflexion_joint", "--bag", str(bag), "--param",
                      "seal_modulus", "--set", "scenario=forced_fz", check=False)  # fmt: skip
    _refused(result, "/rig/actuator_wrench is not the scenario's harmonic force")
