"""Sensor noise of the stated variances (issue 16): ``simulate --noise-seed N``, the nodes'
``noise_seed``, the joint's ``position_noise``.

The statistics: n independent N(0, s^2) samples have a sample variance of relative standard
deviation sqrt(2 / (n - 1)) and a mean of standard deviation s / sqrt(n); every bound is 5 of
those sigmas (a false alarm ~6e-7 per check). The noise of a channel is the noisy run's value
minus the noise-free run's (the model's response is the same: the noise is only published).
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import assert_same_numbers, cab_seat_rounding, vib_twin

from vib_twin.bag.reader import Bag
from vib_twin.models.cab_seat import imu_specific_force, orientation_quaternion
from vib_twin.models.joint_rig import RigOutputs
from vib_twin.runs import Run
from vib_twin.sensor_noise import small_rotations, stream
from vib_twin.systems import get_system, load_values
from vib_twin.systems.cab_seat import CAB_IMU_TOPIC, SEAT_IMU_TOPIC, CabSeatTwin
from vib_twin.systems.isolation_table import TABLE_IMU_TOPIC, IsolationTableTwin
from vib_twin.systems.reflexion_joint import JOINT_TOPIC, ReflexionJointTwin

EPS = float(np.finfo(float).eps)
SIGMAS = 5.0
CAB = {"scenario": "bumps_both_sides_4p4kmh", "duration": 2.0}
TABLE = {"scenario": "lcd_inspection_diagonal", "duration": 1.0}
FREE = {"scenario": "free_response", "duration": 0.05}


def _values(system: str, **extra: Any) -> dict[str, Any]:
    return dict(load_values(get_system(system), None, extra))


def _columns(run: Run) -> dict[str, list[Any]]:
    """Each topic's columns, segment after segment."""
    out: dict[str, list[Any]] = {}
    for segment in run.segments:
        for batch in segment.batches:
            out.setdefault(batch.topic, []).append(batch.columns)
    return out


def _field(run: Run, topic: str, field: str) -> np.ndarray:
    return np.concatenate([getattr(c, field) for c in _columns(run)[topic]])


def rotation_vectors(clean: np.ndarray, noisy: np.ndarray) -> np.ndarray:
    """The body-frame rotation r with noisy = clean * exp(r) (the exact log map)."""
    x, y, z, w = (clean * np.array([-1.0, -1.0, -1.0, 1.0])).T  # the inverse of a unit q
    a, b, c, e = noisy.T
    # d * noisy (Hamilton, xyzw)
    v = np.stack(
        [
            w * a + x * e + y * c - z * b,
            w * b - x * c + y * e + z * a,
            w * c + x * b - y * a + z * e,
        ],
        axis=1,
    )
    s = np.stack([w * e - x * a - y * b - z * c], axis=1)
    norm = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(norm, s[:, 0])
    return np.asarray(v * (angle / np.where(norm > 0, norm, 1.0))[:, None])


def assert_white(noise: np.ndarray, variance: float, what: str) -> None:
    """Each column of ``noise``: mean 0 and sample variance ``variance`` within 5 sigma."""
    n = noise.shape[0]
    mean, var = noise.mean(axis=0), noise.var(axis=0, ddof=1)
    mean_bound = SIGMAS * math.sqrt(variance / n)
    var_bound = SIGMAS * math.sqrt(2.0 / (n - 1))
    assert np.all(np.abs(mean) < mean_bound), f"{what}: means {mean} beyond {mean_bound:.3g}"
    assert np.all(np.abs(var / variance - 1.0) < var_bound), (
        f"{what}: variances {var} vs {variance:g} (relative bound {var_bound:.3g})"
    )


@pytest.mark.parametrize(
    ("system", "extra", "topics"),
    [
        ("cab_seat", CAB, (SEAT_IMU_TOPIC, CAB_IMU_TOPIC)),
        ("isolation_table", TABLE, (TABLE_IMU_TOPIC,)),
    ],
)
def test_imu_noise_has_the_stated_variances(
    system: str, extra: dict[str, Any], topics: tuple[str, ...]
) -> None:
    twin = get_system(system)
    clean_values, noisy_values = _values(system, **extra), _values(system, **extra, noise_seed=11)
    clean, noisy = twin.run(clean_values), twin.run(noisy_values)
    clean_cols, noisy_cols = _columns(clean), _columns(noisy)
    channels: list[np.ndarray] = []
    for topic in topics:
        a = np.concatenate([c.linear_acceleration for c in clean_cols[topic]])
        b = np.concatenate([c.linear_acceleration for c in noisy_cols[topic]])
        w0 = np.concatenate([c.angular_velocity for c in clean_cols[topic]])
        w1 = np.concatenate([c.angular_velocity for c in noisy_cols[topic]])
        q0 = np.concatenate([c.orientation_xyzw for c in clean_cols[topic]])
        q1 = np.concatenate([c.orientation_xyzw for c in noisy_cols[topic]])
        n = len(a)
        # the stated variances are the messages' covariances; unchanged by the noise
        variances = noisy_cols[topic][0].variances
        assert variances == clean_cols[topic][0].variances
        var_o, var_w, var_a = variances
        assert n > 1000
        assert_white(b - a, var_a, f"{topic} linear_acceleration")
        assert_white(w1 - w0, var_w, f"{topic} angular_velocity")
        assert_white(rotation_vectors(q0, q1), var_o, f"{topic} orientation")
        # unit quaternions: |q| = 1 to the rounding of a normalisation
        assert np.max(np.abs(np.linalg.norm(q1, axis=1) - 1.0)) < 4 * EPS
        channels.append((b - a)[:, 2] / math.sqrt(var_a))
    if len(channels) == 2:  # the seat and the cab: independent streams
        n = len(channels[0])
        corr = float(np.corrcoef(channels[0], channels[1])[0, 1])
        assert abs(corr) < SIGMAS / math.sqrt(n), corr


def test_joint_position_noise_has_the_stated_std() -> None:
    twin = get_system("reflexion_joint")
    std = 2e-6  # m or rad: small beside the coordinates, far above their rounding
    clean = _field(twin.run(_values("reflexion_joint", **FREE)), JOINT_TOPIC, "position")
    noisy_values = _values("reflexion_joint", **FREE, noise_seed=5, position_noise=std)
    noisy_run = _columns(twin.run(noisy_values))[JOINT_TOPIC]
    noisy = np.concatenate([c.position for c in noisy_run])
    velocity = np.concatenate([c.velocity for c in noisy_run])
    clean_velocity = _field(twin.run(_values("reflexion_joint", **FREE)), JOINT_TOPIC, "velocity")
    assert np.array_equal(velocity, clean_velocity)  # positions only
    noise = noisy - clean
    assert noise.shape[0] > 400
    # the seven joints have the one std: pooled, 7 n samples
    assert_white(noise.reshape(-1, 1), std**2, "joint positions")


def test_no_seed_publishes_the_model_as_it_is() -> None:
    """noise_seed = -1 (the default): the IMU columns are the model's own, bit for bit."""
    values = _values("cab_seat", **CAB)
    assert values["noise_seed"] == -1
    twin = CabSeatTwin(values)
    _, response = twin.simulate()
    run = get_system("cab_seat").run(values)
    z, zddot = response.position, response.acceleration
    roll, pitch = z[:, 1], z[:, 2]
    assert np.array_equal(
        _field(run, CAB_IMU_TOPIC, "linear_acceleration"),
        imu_specific_force(zddot[:, 0], roll, pitch),
    )
    run = get_system("cab_seat").run(values)
    assert np.array_equal(
        _field(run, SEAT_IMU_TOPIC, "orientation_xyzw"), orientation_quaternion(roll, pitch)
    )


def test_a_topics_noise_is_its_seed_and_name_alone() -> None:
    """The table IMU's acceleration noise is the documented stream of (seed, topic, field),
    whatever else the twin publishes."""
    seed = 123
    system = get_system("isolation_table")
    clean = _field(system.run(_values("isolation_table", **TABLE)), TABLE_IMU_TOPIC,
                   "linear_acceleration")  # fmt: skip
    noisy = _field(system.run(_values("isolation_table", **TABLE, noise_seed=seed)),
                   TABLE_IMU_TOPIC, "linear_acceleration")  # fmt: skip
    var_a = float(_values("isolation_table")["imu.linear_acceleration_variance"])
    want = math.sqrt(var_a) * stream(seed, TABLE_IMU_TOPIC, "linear_acceleration").standard_normal(
        clean.shape
    )
    # clean + noise - clean: the rounding of the sum, at the specific force's ~g
    assert np.max(np.abs((noisy - clean) - want)) < 4 * EPS * 10.0


def test_live_samples_draw_the_runs_noise() -> None:
    """A node builds sample k by the twin's columns of one row: a fresh twin of the seed,
    stepped sample by sample as the node steps, publishes the offline run's noisy rows."""
    values = _values("isolation_table", **TABLE, noise_seed=9)
    offline = _columns(get_system("isolation_table").run(values))
    rows = np.concatenate([c.linear_acceleration for c in offline[TABLE_IMU_TOPIC]])
    quats = np.concatenate([c.orientation_xyzw for c in offline[TABLE_IMU_TOPIC]])
    twin = IsolationTableTwin(values)  # what the node makes
    sim = twin.simulation(twin.planned_trajectory())
    for k in range(sim.steps + 1):
        if k > 0:
            sim.advance()
        msg = dict(twin.live_messages(k, *sim.outputs()))[TABLE_IMU_TOPIC]
        a, o = msg.linear_acceleration, msg.orientation
        # the same draws; the state's fields to the rounding of a row's vs a column's ops
        assert np.allclose([a.x, a.y, a.z], rows[k], rtol=8 * EPS, atol=8 * EPS * 10.0), k
        assert np.allclose([o.x, o.y, o.z, o.w], quats[k], rtol=0, atol=16 * EPS), k


def test_live_rig_draws_the_yaw_runs_position_noise() -> None:
    values = _values(
        "reflexion_joint", scenario="yaw_test", duration=0.02, noise_seed=4, position_noise=1e-6
    )
    clean_values = _values("reflexion_joint", scenario="yaw_test", duration=0.02)
    system = get_system("reflexion_joint")
    clean = _columns(system.run(clean_values))[JOINT_TOPIC]
    noisy = np.concatenate([c.position for c in _columns(system.run(values))[JOINT_TOPIC]])
    twin = ReflexionJointTwin(values)  # what joint_rig_sim makes
    clean_rows = [row for c in clean for row in zip(c.position, c.velocity, strict=True)]
    assert len(clean_rows) == len(noisy)
    for k, (position, velocity) in enumerate(clean_rows):
        out = RigOutputs(tuple(position), tuple(velocity), (0.0, 0.0, 0.0, 0.0))
        assert twin.measured_outputs(out).position == tuple(noisy[k]), k


def test_same_seed_same_bag_another_seed_another(tmp_path: Path) -> None:
    def imu(seed: int | None, name: str) -> tuple[np.ndarray, dict[str, Any]]:
        out = tmp_path / name
        args = ["simulate", "cab_seat", "--scenario", CAB["scenario"], "--duration", "0.5"]
        vib_twin(*args, "--out", str(out), *([] if seed is None else ["--noise-seed", str(seed)]))
        with Bag(out) as bag:
            series = bag.imu(CAB_IMU_TOPIC)
            config = bag.config
            assert config is not None
            data = np.hstack(
                [series.orientation, series.angular_velocity, series.linear_acceleration]
            )
            return data, config

    a, config = imu(3, "a")
    b, _ = imu(3, "b")
    c, _ = imu(4, "c")
    clean, clean_config = imu(None, "clean")
    assert config["parameters"]["noise_seed"] == 3  # the bag records the seed
    assert clean_config["parameters"]["noise_seed"] == -1
    assert np.array_equal(a, b)
    assert not np.any(a == c) and not np.any(a == clean)


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["cab_seat", "--scenario", "bumps_both_sides_4p4kmh", "--noise-seed", "-2"],
         "--noise-seed -2"),
        (["reflexion_joint", "--scenario", "free_response", "--set", "position_noise=1e-6"],
         "position_noise = 1e-06 needs a noise_seed"),
        (["reflexion_joint", "--scenario", "free_response", "--noise-seed", "1",
          "--set", "position_noise=1"], "position_noise"),
    ],
)  # fmt: skip
def test_bad_noise_input_is_refused(tmp_path: Path, args: list[str], says: str) -> None:
    out = tmp_path / "bag"
    result = vib_twin("simulate", *args, "--out", str(out), check=False)
    assert result.returncode == 2, result.stderr
    assert says in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not out.exists()


def test_orientation_noise_keeps_unit_quaternions_for_large_rotations() -> None:
    """The rotation is exact (not first order): unit quaternions, and the rotation recovered
    by the log map, for angles up to ~2 rad (a variance of 0.3 rad^2 per axis)."""
    rng = np.random.default_rng(0)
    q = rng.standard_normal((500, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    r = math.sqrt(0.3) * rng.standard_normal((500, 3))  # |r| < pi for the log map's branch
    turned = small_rotations(q, r)
    assert np.max(np.abs(np.linalg.norm(turned, axis=1) - 1.0)) < 4 * EPS
    assert np.max(np.abs(rotation_vectors(q, turned) - r)) < 1e-12


def test_live_cab_node_publishes_simulates_noise(
    tmp_path: Path, ros_env: dict[str, str], repo_root: Path
) -> None:
    """Real nodes: cab_seat_sim with ``-p noise_seed:=5`` records the IMU rows that
    ``simulate --noise-seed 5`` writes, to the rounding by which the stepped live model and
    the offline modal history differ (test_live_cab_seat: ~1e-9 of the largest value, ~1e-8
    m/s^2 here); the noise (0.01 m/s^2, 0.001 rad std) is ~1e6 times that."""
    from test_live_cab_seat import imu_rows, read_bag

    scenario, duration = CAB["scenario"], "0.5"
    live_out, offline_out = tmp_path / "live", tmp_path / "offline"
    env = ros_env | {"VIB_TWIN_SIM_ARGS": f"-p noise_seed:=5 -p duration:={duration}"}
    result = subprocess.run(
        ["bash", str(repo_root / "launch" / "cab_seat.sh"), scenario, str(live_out)],
        env=env, capture_output=True, text=True, timeout=120, cwd=repo_root,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    args = ["--scenario", scenario, "--duration", duration, "--noise-seed", "5"]
    vib_twin("simulate", "cab_seat", *args, "--out", str(offline_out))
    clean_out = tmp_path / "clean"
    vib_twin("simulate", "cab_seat", *args[:4], "--out", str(clean_out))
    live, offline, clean = read_bag(live_out), read_bag(offline_out), read_bag(clean_out)
    for topic in (SEAT_IMU_TOPIC, CAB_IMU_TOPIC):
        a, b, c = (imu_rows(bag[topic]) for bag in (live, offline, clean))
        assert a.shape == b.shape and len(a) == 501
        np.testing.assert_array_equal(a[:, 0], b[:, 0])
        rounding = cab_seat_rounding(len(a), scenario=scenario)
        assert_same_numbers(a[:, 1:], b[:, 1:], topic, rounding=rounding)
        # and every value carries noise: none is the noise-free run's
        assert np.min(np.abs(b[:, 1:7] - c[:, 1:7])) > 0.0
