"""``vib-twin`` on the pipe-joint twin: free response against the paper, the offline yaw test."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_cli import read_mcap, vib_twin

from vib_twin.models.reflexion_joint import ReflexionJointModel
from vib_twin.systems import get_system, load_values


def test_free_response_reproduces_the_papers_three_figures(tmp_path: Path) -> None:
    # Seed 002 section 4: a ~975 Hz ball X vibration dying out, X -> 0.24 mm, a ~3.8 Hz
    # vertical/pitch mode (acceptance: within 15 %).
    bag = tmp_path / "free"
    vib_twin(
        "simulate", "reflexion_joint", "--scenario", "free_response", "--duration", "0.12",
        "--out", str(bag),
    )  # fmt: skip
    joints = read_mcap(bag)["/rig/joint_states"]
    stamps = np.array([m.header.stamp.nanosec for m in joints])
    assert len(joints) == 1201 and set(np.diff(stamps)) == {100_000}  # 10 kHz >= 4 kHz
    assert list(joints[0].name) == ["ball_x", "ball_y", "ball_z", "slider_x", "yaw", "pitch",
                                    "roll"]  # fmt: skip
    assert joints[0].position[3] == pytest.approx(0.22)  # x_G(0) = d
    free = json.loads(vib_twin("analyze", str(bag), "--json").stdout)["free"]
    assert abs(free["ball_x_final_mean_m"] / 0.24e-3 - 1) < 0.15
    assert abs(free["ball_x_ringing_hz"] / 975.0 - 1) < 0.15
    x = np.array([m.position[0] for m in joints])
    early, late = np.ptp(x[100:300]), np.ptp(x[1000:])
    assert late < 0.2 * early  # the ringing dies out early
    modes = json.loads(vib_twin("modes", "reflexion_joint", "--json").stdout)
    pitch = [m for m in modes["modes"] if m["dominant"] == "ball_pitch"]
    assert pitch and abs(pitch[0]["frequency_hz"] / 3.8 - 1) < 0.15


def test_offline_yaw_test_tracks_and_holds(tmp_path: Path) -> None:
    bag = tmp_path / "yaw"
    vib_twin(
        "simulate", "reflexion_joint", "--scenario", "yaw_test", "--duration", "2.5",
        "--out", str(bag),
    )  # fmt: skip
    result = json.loads(vib_twin("analyze", str(bag), "--json", "--basquin-exponent", "3").stdout)
    y = result["yaw_test"]
    assert y["test_period_s"] == pytest.approx(2.0, rel=1e-3)
    assert y["tracking"]["rms_percent_of_amplitude"] < 1.0
    assert y["tracking"]["max_rad"] < 0.01 * y["yaw_amplitude_rad"] * 3
    assert y["held_dof_max_abs"] == {"ball_y": 0.0, "ball_z": 0.0, "pitch": 0.0, "roll": 0.0}
    # the rig carries the joint's weight on ball_y and the slider's moment m1 g x_G on pitch
    model = ReflexionJointModel()
    p = model.parameters
    lam = y["constraint_forces"]
    assert lam["ball_y"]["mean"] == pytest.approx((p.slider_mass + p.ball_mass) * p.gravity)
    assert lam["pitch"]["mean"] == pytest.approx(p.slider_mass * p.gravity * 0.221, rel=1e-4)
    assert lam["ball_z"]["cycles"] > 1 and lam["ball_z"]["damage_equivalent_range"] > 0
    d = y["durability"]
    assert d["basquin_exponent"] == 3.0 and d["equivalent_cycles"] == pytest.approx(1.25)
    # DEL with m: (sum n S^m / N_eq)^(1/m) lies between the r.m.s.-like and the max range
    assert 0 < d["actuator_F_Z_n"]["damage_equivalent_range"]
    assert d["actuator_F_Z_n"]["max_range"] > 0


def test_controller_target_in_config_is_the_models_equilibrium() -> None:
    values = load_values(get_system("reflexion_joint"), None, {})
    eq = ReflexionJointModel().equilibrium()
    assert values["yaw_controller.ball_x_target"] == pytest.approx(eq[0], abs=1e-12)
    assert values["yaw_controller.arm"] == values["e"]
    assert abs(eq[0] / 0.24e-3 - 1) < 0.05  # the paper's X-bar


def test_controller_parameters_reach_the_offline_run(tmp_path: Path) -> None:
    bag = tmp_path / "saturated"
    vib_twin(
        "simulate", "reflexion_joint", "--scenario", "yaw_test", "--duration", "0.05",
        "--set", "yaw_controller.force_limit=500", "--out", str(bag),
    )  # fmt: skip
    forces = np.array([[m.wrench.force.x, m.wrench.force.z]
                       for m in read_mcap(bag)["/rig/actuator_wrench"]])  # fmt: skip
    assert np.abs(forces).max() == 500.0  # saturated at the limit
    bad = vib_twin("simulate", "reflexion_joint", "--scenario", "yaw_test", "--set",
                   "yaw_controller.proportional_gian=1", "--out", str(tmp_path / "x"),
                   check=False)  # fmt: skip
    assert bad.returncode == 2 and "did you mean 'yaw_controller.proportional_gain'" in bad.stderr
    assert not (tmp_path / "x").exists()


def test_restoring_moment_plot_and_analysis_options(tmp_path: Path, repo_root: Path) -> None:
    png = tmp_path / "moments.png"
    vib_twin("restoring-moment", "--plot", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    bad = vib_twin("restoring-moment", "--plot", str(tmp_path / "m.txt"), check=False)
    assert bad.returncode == 2 and "must end in .png" in bad.stderr
    cab = repo_root / "bags" / "reference" / "cab_seat_bumps_both_sides_400hz"
    refused = vib_twin("analyze", str(cab), "--basquin-exponent", "3", check=False)
    assert refused.returncode == 2 and "does not apply to cab_seat" in refused.stderr
