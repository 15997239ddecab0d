"""The isolation-table twin live over DDS (trajectory node + table node + recorder)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import EPS, vib_twin
from test_live_cab_seat import joint_rows, read_bag

from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.isolation_table import MassMotion
from vib_twin.systems.base import load_values
from vib_twin.systems.isolation_table import IsolationTableSystem, IsolationTableTwin

SCENARIO = "lcd_inspection_diagonal"


def _static_matrices() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, K and F of the scenario's table at rest at t = 0 (what its static equilibrium
    solves)."""
    twin = IsolationTableTwin(load_values(IsolationTableSystem(), None, {"scenario": SCENARIO}))
    trajectory = twin.planned_trajectory()
    model = twin.model(trajectory)
    motion = model.mass_motion(trajectory.evaluate, np.zeros(1))
    still = MassMotion(
        motion.position, np.zeros_like(motion.velocity), np.zeros_like(motion.acceleration)
    )
    m, _, k, f = model.matrices(still)
    return m[0], k[0], f[0]


def _equilibrium_condition_times_size() -> float:
    """cond(K) |x0| of the static equilibrium K x0 = F."""
    _, k, f = _static_matrices()
    return float(np.linalg.cond(k) * np.linalg.norm(np.linalg.solve(k, f)))


def _highest_table_omega() -> float:
    m, k, _ = _static_matrices()
    return float(np.sqrt(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(m, k))))))


@pytest.fixture(scope="module")
def live_bag(
    tmp_path_factory: pytest.TempPathFactory, ros_env: dict[str, str], repo_root: Path
) -> Path:
    out = tmp_path_factory.mktemp("live_table") / "table_live"
    result = subprocess.run(
        ["bash", str(repo_root / "launch" / "isolation_table.sh"), SCENARIO, str(out)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=repo_root,
    )
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def offline_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("offline_table") / "table_offline"
    vib_twin("simulate", "isolation_table", "--scenario", SCENARIO, "--out", str(out))
    return out


def test_live_bag_equals_offline_simulation(live_bag: Path, offline_bag: Path) -> None:
    live, offline = read_bag(live_bag), read_bag(offline_bag)
    for topic in ("/table/joint_states", "/xy_stage/joint_states"):
        a, b = joint_rows(live[topic]), joint_rows(offline[topic])
        assert a.shape == b.shape and a.shape[0] == 13401  # 7.4 s move + 6 s settling at 1 kHz
        np.testing.assert_array_equal(np.diff(a[:, 0]), 1_000_000)
        np.testing.assert_array_equal(a, b)
    for topic in ("/table/imu",):
        la = np.array(
            [
                [
                    m.linear_acceleration.x,
                    m.linear_acceleration.y,
                    m.linear_acceleration.z,
                    m.angular_velocity.y,
                ]
                for m in live[topic]
            ]
        )
        oa = np.array(
            [
                [
                    m.linear_acceleration.x,
                    m.linear_acceleration.y,
                    m.linear_acceleration.z,
                    m.angular_velocity.y,
                ]
                for m in offline[topic]
            ]
        )
        np.testing.assert_array_equal(la, oa)
    traj = live["/xy_stage/trajectory"]
    assert len(traj) == 1 and list(traj[0].joint_names) == ["stage_x", "stage_y"]


def test_recorded_stage_motion_is_table2(live_bag: Path) -> None:
    msgs = read_bag(live_bag)["/xy_stage/joint_states"]
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])
    pos = np.array([m.position for m in msgs])
    vel = np.array([m.velocity for m in msgs])
    acc = np.gradient(vel, t, axis=0)
    np.testing.assert_allclose(np.abs(vel).max(axis=0), [0.2, 0.083], rtol=1e-9)
    np.testing.assert_allclose(np.abs(acc).max(axis=0), [0.5, 0.5], rtol=1e-3)
    np.testing.assert_allclose(pos[0], [-0.7, -0.3], atol=1e-12)
    np.testing.assert_allclose(pos[-1], [0.7, 0.3], atol=1e-12)


def test_analysis_reports_settling_vc_class_and_horizontal_over_vertical(live_bag: Path) -> None:
    result = vib_twin("analyze", str(live_bag), "--json")
    doc = json.loads(result.stdout)
    assert doc["system"] == "isolation_table"
    assert doc["move_end_s"] == pytest.approx(7.4, abs=1e-9)
    assert 0.5 < doc["settling_time_s"] < 6.0
    assert doc["horizontal_exceeds_vertical"] is True  # the paper's finding (Fig. 8)
    assert doc["vc_class_after_settling"].startswith("VC-")
    x = doc["dofs"]["table_x"]
    assert x["settled"] and x["residual_amplitude"] < x["tolerance"]
    assert doc["stage"]["stage_x"]["peak_speed"] == pytest.approx(0.2, rel=1e-6)


def test_msg_examples_match_live_output(live_bag: Path, repo_root: Path) -> None:
    import yaml
    from test_live_cab_seat import _numbers, _same_structure, _stamp_of, message_to_dict, ns

    msgs = read_bag(live_bag)
    folder = repo_root / "msg_examples" / "isolation_table"
    # Made on another machine. The run is compiled RK4 and numpy elementwise arithmetic:
    # the same IEEE operations, the same bits anywhere, but for two things. numpy's SIMD
    # sin/cos (the IMU's orientation) may differ by an ulp or two: rtol 4 EPS. And the
    # static equilibrium x0 is a LAPACK solve, backward stable: off by at most
    # ~6 EPS cond(K) |x0|, to which the table responds as to a step (at most twice it in
    # displacement, omega_max times that in velocity, omega_max^2 + g in acceleration).
    shift = 2 * 6 * EPS * _equilibrium_condition_times_size()
    omega = _highest_table_omega()
    atol = {
        "position": shift,
        "orientation": shift,
        "velocity": omega * shift,
        "angular_velocity": omega * shift,
        "linear_acceleration": (omega**2 + STANDARD_GRAVITY) * shift,
    }
    for path in sorted(folder.glob("*.yaml")):
        topic = "/" + path.stem.replace("__", "/")
        example = yaml.safe_load(path.read_text())
        if topic in ("/vib_twin/config",):
            continue
        if topic == "/xy_stage/trajectory":
            live = message_to_dict(msgs[topic][0])
        else:
            live = next(
                message_to_dict(m) for m in msgs[topic] if ns(_stamp_of(m)) == 5_000_000_000
            )
        assert _same_structure(example, live), topic
        for key in example:
            np.testing.assert_allclose(
                _numbers(live[key]), _numbers(example[key]), rtol=4 * EPS,
                atol=atol.get(key, 0.0), err_msg=f"{topic} {key}",
            )  # fmt: skip
