"""vib-twin calibrate --modes: modal updating of the twin's parameters (issue 16)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import vib_twin

TABLE_2 = Path(__file__).resolve().parents[1] / "config" / "cab_seat_table2_modes.yaml"
SEED_CASE = (
    "--param", "mount_stiffness[0,1]", "--param", "mount_stiffness[2,3]",
    "--param", "cab_roll_inertia", "--param", "operator_mass",
)  # fmt: skip
K_MOUNT, K_SEAT = 3693500.0, 12900.0


def calibrate(*args: str, check: bool = True) -> Any:
    result = vib_twin("calibrate", "cab_seat", *args, "--json", check=check)
    return json.loads(result.stdout) if check else result


def poles_hz(doc: dict[str, Any]) -> dict[str, float]:
    """|s| / 2 pi of each oscillatory mode of ``modes --json``, by dominant DOF."""
    return {
        m["dominant"]: m["damped_frequency_hz"] / math.sqrt(1 - m["damping_ratio"] ** 2)
        for m in doc["modes"]
        if m["kind"] == "oscillatory"
    }


def test_table_2_is_matched_within_half_a_percent_with_intervals(tmp_path: Path) -> None:
    out = tmp_path / "calibrated.yaml"
    doc = calibrate(
        "--modes", str(TABLE_2), "--set", "operator_mass=50", *SEED_CASE, "--out", str(out)
    )
    measured = {
        m["dominant"]: m["frequency_hz"] for m in yaml.safe_load(TABLE_2.read_text())["modes"]
    }
    for row in doc["fit"]["modes"]:
        assert abs(row["error_percent"]) < 0.5, row
    for p in doc["parameters"]:
        lo, hi = p["factor_ci95"]
        assert lo < p["factor"] < hi
    # four groups, four frequencies: determined, the relative sensitivities well conditioned
    assert doc["fit"]["dof"] == 0 and doc["condition_number"] < 100
    # the params file is the whole set, taken as it is by `modes --config`
    model = json.loads(vib_twin("modes", "cab_seat", "--config", str(out), "--json").stdout)
    for dof, hz in poles_hz(model).items():
        assert abs(hz - measured[dof]) / measured[dof] < 0.005
    params = yaml.safe_load(out.read_text())["cab_seat_sim"]["ros__parameters"]
    front, rear = doc["parameters"][0]["value"], doc["parameters"][1]["value"]
    assert params["mount_stiffness"] == pytest.approx([*front, *rear], rel=1e-12)
    assert params["seat_stiffness"] == K_SEAT  # not fitted: as it was
    # and the node's own check of --ros-args --params-file takes it (raises if not)
    from vib_twin.nodes import cab_seat_sim
    from vib_twin.nodes.ros_args import check_ros_args

    check_ros_args(
        ["--ros-args", "--params-file", str(out)], "cab_seat_sim", cab_seat_sim.INTERFACE.schema
    )


def test_hidden_parameters_are_recovered_from_the_models_own_modes(tmp_path: Path) -> None:
    truth = {"front": 1.25, "rear": 0.85, "seat": 0.8}
    hidden = (
        f"mount_stiffness=[{truth['front'] * K_MOUNT!r}, {truth['front'] * K_MOUNT!r}, "
        f"{truth['rear'] * K_MOUNT!r}, {truth['rear'] * K_MOUNT!r}]"
    )
    perturbed = vib_twin(
        "modes", "cab_seat", "--set", hidden, "--set", f"seat_stiffness={truth['seat'] * K_SEAT!r}",
        "--json",
    ).stdout  # fmt: skip
    modes = json.loads(perturbed)
    for m in modes["modes"]:  # as an identification states them: 0.5 % (1 sigma)
        m["frequency_std_hz"] = 0.005 * m["damped_frequency_hz"]
    path = tmp_path / "measured.json"
    path.write_text(json.dumps(modes))
    doc = calibrate(
        "--modes", str(path),
        "--param", "mount_stiffness[0,1]", "--param", "mount_stiffness[2,3]",
        "--param", "seat_stiffness",
    )  # fmt: skip
    # exact data, condition number ~10: the optimum is the truth to the solver's tolerance
    for p, expected in zip(doc["parameters"], truth.values(), strict=True):
        assert p["factor"] == pytest.approx(expected, rel=1e-6)
        lo, hi = p["factor_ci95"]
        assert lo < expected < hi
        assert hi / lo < 1.5  # 0.5 % frequencies bound the factors to a few %
    assert doc["fit"]["sigma"] == "stated"


def test_modes_without_dominant_pair_by_frequency_order(tmp_path: Path) -> None:
    table = yaml.safe_load(TABLE_2.read_text())
    for m in table["modes"]:
        del m["dominant"]
    path = tmp_path / "plain.yaml"
    path.write_text(yaml.safe_dump(table))
    by_order = calibrate("--modes", str(path), "--set", "operator_mass=50", *SEED_CASE)
    by_dof = calibrate("--modes", str(TABLE_2), "--set", "operator_mass=50", *SEED_CASE)
    for a, b in zip(by_order["parameters"], by_dof["parameters"], strict=True):
        assert a["factor"] == pytest.approx(b["factor"], rel=1e-9)


def test_four_mounts_apart_from_three_modes_are_refused(tmp_path: Path) -> None:
    table = yaml.safe_load(TABLE_2.read_text())
    table["modes"] = table["modes"][1:]  # the cab's three
    path = tmp_path / "cab.yaml"
    path.write_text(yaml.safe_dump(table))
    params = [a for i in range(4) for a in ("--param", f"mount_stiffness[{i}]")]
    result = calibrate("--modes", str(path), *params, check=False)
    assert result.returncode == 2 and result.stdout == ""
    assert len(result.stderr.splitlines()) == 1
    assert "cannot tell apart mount_stiffness[0], mount_stiffness[1]" in result.stderr


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (("--param", "seat_stifness"), "seat_stifness is not a parameter"),
        (("--param", "mount_stiffness", "--param", "mount_stiffness[1]"), "overlaps"),
        (("--param", "mount_stiffness[0,1]", "--param", "mount_stiffness[1,2]"), "overlaps"),
        (("--param", "mount_stiffness[4]"), "has 4 elements"),
        (("--param", "operator_mass"), "--set operator_mass=VALUE"),
    ],
)
def test_bad_parameters_are_one_line(tmp_path: Path, args: tuple[str, ...], says: str) -> None:
    out = tmp_path / "never.yaml"
    result = calibrate("--modes", str(TABLE_2), *args, "--out", str(out), check=False)
    assert result.returncode == 2 and says in result.stderr
    assert len(result.stderr.splitlines()) == 1 and not out.exists()


def test_a_modes_file_that_pairs_with_nothing_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "yaw.yaml"
    path.write_text("modes:\n  - {frequency_hz: 12.0, dominant: cab_yaw}\n")
    out = tmp_path / "never.yaml"
    result = calibrate(
        "--modes", str(path), "--param", "mount_stiffness", "--out", str(out), check=False
    )
    assert result.returncode == 2 and not out.exists()
    assert "mode 1 (dominant cab_yaw) pairs with no mode of the model" in result.stderr
    assert len(result.stderr.splitlines()) == 1
    path.write_text("modes:\n  - {frequency_hz: 900.0}\n")  # 25x the cab's highest mode
    result = calibrate("--modes", str(path), "--param", "seat_stiffness", check=False)
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1
    assert "mode 1 (900 Hz) pairs with no mode of the model" in result.stderr
    path.write_text("modes: []\n")
    result = calibrate("--modes", str(path), "--param", "mount_stiffness", check=False)
    assert result.returncode == 2 and "non-empty list under 'modes'" in result.stderr


def test_a_seat_stiffness_interval_is_that_of_a_one_dof_oscillator(tmp_path: Path) -> None:
    """The seat on the far stiffer cab is nearly a 1-DOF oscillator on a fixed base, whose pole
    is |s| = sqrt(k/m) whatever its damping: d ln f / d ln k = 1/2, so a 1 % sigma on f gives
    sd(ln k) = 2 %, the 95 % interval exp(+-1.96 x 0.02); the cab's coupling moves it < 1 %."""
    path = tmp_path / "seat.yaml"
    path.write_text("modes:\n  - {frequency_hz: 4.0, frequency_std_hz: 0.04, dominant: seat_z}\n")
    doc = calibrate("--modes", str(path), "--param", "seat_stiffness")
    (p,) = doc["parameters"]
    lo, hi = p["factor_ci95"]
    assert math.log(hi / lo) / 2 == pytest.approx(1.959964 * 2 * 0.01, rel=0.01)
    assert math.sqrt(lo * hi) == pytest.approx(p["factor"], rel=1e-9)  # symmetric in ln


def test_damping_ratios_with_a_stated_sigma_fit_the_mount_damping(tmp_path: Path) -> None:
    truth = 1.6
    modes = json.loads(
        vib_twin("modes", "cab_seat", "--set", f"mount_damping={truth * 1558.7!r}", "--json").stdout
    )
    for m in modes["modes"]:
        m["damping_std"] = 0.002
    path = tmp_path / "damped.json"
    path.write_text(json.dumps(modes))
    doc = calibrate("--modes", str(path), "--param", "mount_damping")
    assert doc["parameters"][0]["factor"] == pytest.approx(truth, rel=1e-6)
    # frequency_std_hz absent: 1 % default, not stated
    assert doc["fit"]["sigma"].startswith("default 1 %")


def test_frequency_order_pairing_skips_a_model_mode_the_band_missed() -> None:
    from vib_twin.calibration.measured_modes import in_order

    # Table 2's cab modes without the seat's: each onto its own, the 2.19 Hz seat mode left
    assert in_order([16.12, 22.87, 34.87], [2.19, 17.40, 22.59, 36.10]) == [1, 2, 3]
    assert in_order([2.18, 34.87], [2.19, 17.40, 22.59, 36.10]) == [0, 3]
    assert in_order([1.0, 2.0, 3.0], [1.0, 2.0]) == [None, None, None]
