"""``vib-twin identify`` (issue 16): modes identified from a simulated cab bag against the
model's own poles.

The bag: the cab driven by independent broadband base motion at its four mounts
(scenario ``broadband_mounts``, 1-50 Hz, 20 s) with white IMU noise at the twin's stated
variances (``noise_seed``). The truth is independent of the identification: the poles s of
(M, C, K) from a state-space eigen-solution here, f = |s| / 2 pi, zeta = -Re s / |s|, and the
complex mode shapes carried to the IMU channels through the project's sensor functions
(linearised about rest by central differences).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from conftest import vib_twin

from vib_twin.analysis import identification
from vib_twin.analysis.identify_bag import EXCITATIONS, INPUT_TOPICS, read_channels
from vib_twin.analysis.identify_stream import identify_streamed
from vib_twin.bag.reader import Bag
from vib_twin.models.cab_seat import body_angular_velocity, imu_specific_force
from vib_twin.systems import get_system, load_values
from vib_twin.systems.cab_seat import CabSeatTwin
from vib_twin.systems.isolation_table import IsolationTableTwin

BAND = (3.0, 46.0)
# The identification's own bias at this rate and record, beyond its scatter: decimation's
# filter and the finite lag span (the B7 study: |bias| <= 0.03 % in f, 1e-4 in zeta at
# 100 Hz for these modes; here 167 Hz). Bounded by 0.05 % of f and 0.001 in zeta.
F_BIAS, Z_BIAS = 5e-4, 1e-3


def _truth() -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Poles (upper half plane, by |s|) and sensor-space shapes "TOPIC AXIS" -> (modes,)."""
    system = get_system("cab_seat")
    model = CabSeatTwin(load_values(system, None, {})).model
    m, c, k = model.mass_matrix, model.damping_matrix, model.stiffness_matrix
    n = m.shape[0]
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    lam, vec = scipy.linalg.eig(a)
    keep = lam.imag > 0
    lam, phi = lam[keep], vec[:n, keep]
    order = np.argsort(np.abs(lam))
    lam, phi = lam[order], phi[:, order]

    def sensors(z: np.ndarray, zd: np.ndarray, zdd: np.ndarray) -> dict[str, float]:
        roll, pitch = z[1:2], z[2:3]
        gyro = body_angular_velocity(roll, zd[2:3], zd[1:2])[0]
        out = {}
        for topic, vertical in (("/cab/imu", zdd[0:1]), ("/seat/imu", zdd[3:4])):
            f = imu_specific_force(vertical, roll, pitch)[0]
            for j, axis in enumerate("xyz"):
                out[f"{topic} {axis}"] = float(f[j])
                out[f"{topic} gyro {axis}"] = float(gyro[j])
        return out

    h = 1e-6
    zero = np.zeros(n)
    rest = sensors(zero, zero, zero)
    shapes = {name: np.zeros(lam.size, complex) for name in rest}
    for which, factor in ((0, np.ones_like(lam)), (1, lam), (2, lam**2)):
        for i in range(n):
            e = np.zeros(n)
            e[i] = h
            plus = [zero, zero, zero]
            minus = [zero, zero, zero]
            plus[which], minus[which] = e, -e
            hi, lo = sensors(*plus), sensors(*minus)
            for name in rest:
                shapes[name] += (hi[name] - lo[name]) / (2 * h) * factor * phi[i]
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam), shapes


TRUE_F, TRUE_Z, TRUE_SHAPES = _truth()


DURATION = 20.0  # s: sigma of f scales as 1/sqrt(T); the bounds below are in sigma
FIELD_S = 8.0


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("identify") / "whole"
    vib_twin(
        "simulate", "cab_seat", "--scenario", "broadband_mounts", "--duration", str(DURATION),
        "--set", "noise_seed=11", "--out", str(out), "--topics", "/cab/imu", "/seat/imu",
        "/cab/mounts", "/vib_twin/config",
    )  # fmt: skip
    return out


def _run(*args: str) -> Any:
    return json.loads(vib_twin("identify", *args, "--json").stdout)


def _field(root: Path, *extra: str) -> Path:
    """8 s of the cab and mount topics, no /vib_twin/config: a field bag."""
    vib_twin(
        "simulate", "cab_seat", "--scenario", "broadband_mounts", "--duration", str(FIELD_S),
        "--topics", "/cab/imu", "/cab/mounts", "--out", str(root), "--set", "noise_seed=2",
        *extra,
    )  # fmt: skip
    return root


@pytest.fixture(scope="module")
def field_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _field(tmp_path_factory.mktemp("field") / "field")


@pytest.fixture(scope="module")
def identified(bag: Path) -> Any:
    return _run(str(bag), "--band", *map(str, BAND))


@pytest.fixture(scope="module")
def channels(bag: Path) -> Any:
    with Bag(bag) as b:
        return read_channels(b, ["/cab/imu", "/seat/imu"], BAND, None)


def _weights(ch: Any) -> dict[str, float]:
    """1 / r.m.s. of each channel: a MAC over mixed units (m/s^2, rad/s)."""
    return {n: 1 / float(np.std(ch.y[:, j])) for j, n in enumerate(ch.names)}


def _pair(f: float) -> int:
    return int(np.argmin(np.abs(TRUE_F - f) / TRUE_F))


def test_input_output_modes_match_the_models_poles_within_their_sigma(
    identified: Any, channels: Any
) -> None:
    doc = identified
    assert doc["method"].startswith("covariance SSI, input-output")
    for mode in doc["modes"]:  # the keys, every mode inside the asked band
        assert {"frequency_hz", "damping_ratio", "frequency_std_hz", "damping_std", "shape"} <= set(
            mode
        )
        assert BAND[0] <= mode["frequency_hz"] <= BAND[1]
    found = {_pair(m["frequency_hz"]): m for m in doc["modes"]}
    assert len(found) == len(doc["modes"])  # no mode twice, none spurious
    # roll, pitch, heave (f 17-36 Hz, zeta 0.02-0.05) are well excited; the seat mode
    # (zeta 0.70) is too damped for a short record (B7: found at 120 s)
    assert {1, 2, 3} <= set(found)
    w = _weights(channels)
    for index, mode in found.items():
        f0, z0 = TRUE_F[index], TRUE_Z[index]
        sf, sz = mode["frequency_std_hz"], mode["damping_std"]
        assert 0 < sf < 0.01 * f0 and 0 < sz < 0.2 * z0, mode
        assert abs(mode["frequency_hz"] - f0) < 4 * sf + F_BIAS * f0, (index, mode, f0)
        assert abs(mode["damping_ratio"] - z0) < 4 * sz + Z_BIAS, (index, mode, z0)
        names = list(mode["shape"])
        got = np.array([mode["shape"][n] * w[n] for n in names])
        assert max(abs(v) for v in mode["shape"].values()) == 1.0
        # the model's complex shape made real the same way: rotated to its largest
        # component (physical units), the real part (a gyro 90 deg from an accelerometer
        # drops out of both)
        model = np.array([TRUE_SHAPES[n][index] for n in names])
        want = identification.real_shape(model) * np.array([w[n] for n in names])
        mac = np.dot(want, got) ** 2 / (np.dot(want, want) * np.dot(got, got))
        assert mac > 0.9, (index, mac)


def test_output_only_path_finds_the_well_excited_modes(channels: Any) -> None:
    """The same bag without its input: the mounts' forces are not white, so output-only
    carries a bias of about one sigma (B7: up to 0.4 %); within 4 sigma + 1 %."""
    ch = channels
    result = identification.identify(ch.y, ch.rate_hz, BAND, ch.names, None)
    assert result.method.startswith("covariance SSI, output-only")
    found = {_pair(m.frequency_hz): m for m in result.modes}
    assert {1, 3} <= set(found)
    for index, m in found.items():
        f0 = TRUE_F[index]
        assert abs(m.frequency_hz - f0) < 4 * m.frequency_std_hz + 0.01 * f0, (index, m)
        assert abs(m.damping_ratio - TRUE_Z[index]) < 4 * m.damping_std + 0.01, (index, m)


def test_a_split_bag_reads_and_identifies_as_its_whole(field_bag: Path, tmp_path: Path) -> None:
    """The same run in 8 files of 1 s: the same samples, the same decimation over the whole
    topic (so the same identification: it is a function of these arrays alone)."""
    split = _field(tmp_path / "split", "--max-duration", "1")
    got = []
    for path in (field_bag, split):
        with Bag(path) as b:
            assert (len(b.files) == 1) == (path == field_bag)
            got.append(read_channels(b, ["/cab/imu"], BAND, EXCITATIONS["cab_seat"]))
    whole, parts = got
    assert parts.names == whole.names and parts.rate_hz == whole.rate_hz
    np.testing.assert_array_equal(parts.y, whole.y)
    assert whole.u is not None and parts.u is not None
    np.testing.assert_array_equal(parts.u, whole.u)
    # identify BAG streams the record (the memory of a block): the split bag's blocks are
    # the whole one's, so the same numbers to the bit; and the in-memory path's to
    # rounding (the sums centred last, not first), far below sigma
    streamed = []
    for path in (field_bag, split):
        with Bag(path) as b:
            streamed.append(
                identify_streamed(b, ["/cab/imu"], BAND, EXCITATIONS["cab_seat"]).as_dict()
            )
    assert streamed[0] == streamed[1]
    memory = identification.identify(whole.y, whole.rate_hz, BAND, whole.names, whole.u)
    assert len(memory.modes) == len(streamed[0]["modes"]) > 0
    for m, d in zip(memory.modes, streamed[0]["modes"], strict=True):
        assert abs(d["frequency_hz"] - m.frequency_hz) < 1e-3 * m.frequency_std_hz
        assert abs(d["damping_ratio"] - m.damping_ratio) < 1e-3 * m.damping_std
        assert d["shape"] == pytest.approx(m.shape, abs=1e-6)


def test_windows_give_one_result_each(field_bag: Path) -> None:
    """Two 4 s windows of the 8 s field bag; a band from 10 Hz keeps the block rows (half a
    period of its bottom) few enough for 4 s. The roll mode, the best excited, in each."""
    docs = _run(
        str(field_bag), "--system", "cab_seat", "--band", "10", "46", "--window", "4",
        "--step", "4",
    )  # fmt: skip
    assert isinstance(docs, list) and len(docs) == 2  # 0-4, 4-8 s
    for doc in docs:
        assert doc["method"].startswith("covariance SSI, input-output")
        assert any(abs(m["frequency_hz"] - TRUE_F[1]) < 0.01 * TRUE_F[1] for m in doc["modes"])


def test_input_topic_is_the_cabs_mounts() -> None:
    assert INPUT_TOPICS["cab_seat"] == "/cab/mounts"
    assert INPUT_TOPICS["isolation_table"] == "/xy_stage/joint_states"


def _table_poles(positions: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """f = |s| / 2 pi and zeta of the stopped table's poles (by |s|), one row per stage
    position: the stage's masses move the table's modes by up to 0.3 % over its travel."""
    twin = IsolationTableTwin(
        load_values(get_system("isolation_table"), None, {"scenario": "raster_scan"})
    )
    model = twin.model(twin.planned_trajectory())
    fs, zs = [], []
    for q in positions:
        m, c, k = model.stopped_matrices(np.array(q))
        n = m.shape[0]
        a = np.block(
            [[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]]
        )
        lam = np.linalg.eigvals(a)
        lam = lam[lam.imag > 0]
        lam = lam[np.argsort(np.abs(lam))]
        fs.append(np.abs(lam) / (2 * np.pi))
        zs.append(-lam.real / np.abs(lam))
    return np.array(fs), np.array(zs)


def test_the_table_is_identified_input_output_from_its_stage_move(tmp_path: Path) -> None:
    """A raster scan (21 s) with the table IMU's stated noise: the stage setpoints'
    accelerations are the input. Each mode found lies within 4 sigma (+ the identification's
    bias) of the model's poles over the stage's travel (x -0.6..0.6 m, y -0.1..0.1 m); the
    x/y translations (3.15 / 3.37 Hz, zeta 0.10) are the ones a horizontal move excites."""
    bag = tmp_path / "table"
    vib_twin(
        "simulate", "isolation_table", "--scenario", "raster_scan", "--set", "noise_seed=3",
        "--topics", "/table/imu", "/xy_stage/joint_states", "/vib_twin/config",
        "--out", str(bag),
    )  # fmt: skip
    doc = _run(str(bag))
    assert doc["method"].startswith("covariance SSI, input-output"), doc["method"]
    f, z = _table_poles([[x, y] for x in (-0.6, 0.0, 0.6) for y in (-0.1, 0.0, 0.1)])
    lo_f, hi_f, lo_z, hi_z = f.min(axis=0), f.max(axis=0), z.min(axis=0), z.max(axis=0)
    assert doc["modes"]
    for mode in doc["modes"]:
        j = int(np.argmin(np.abs(f[0] - mode["frequency_hz"])))
        assert j in (0, 1), mode  # a translation, not a rocking mode (zeta 0.19)
        sf, sz = mode["frequency_std_hz"], mode["damping_std"]
        assert 0 < sf < 0.01 * f[0, j] and 0 < sz < 0.2 * z[0, j], mode
        off_f = max(lo_f[j] - mode["frequency_hz"], mode["frequency_hz"] - hi_f[j], 0.0)
        off_z = max(lo_z[j] - mode["damping_ratio"], mode["damping_ratio"] - hi_z[j], 0.0)
        assert off_f < 4 * sf + F_BIAS * f[0, j], (mode, lo_f[j], hi_f[j])
        assert off_z < 4 * sz + Z_BIAS, (mode, lo_z[j], hi_z[j])


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--band", "3", "600"], "Nyquist"),
        (["--band", "10", "5"], "--band 10 5"),
        (["--window", "9", "--step", "5"], "longer than the record"),
        (["--window", "10"], "--step"),
        (["--topics", "/cab/mounts"], "sensor_msgs/msg/Imu"),
    ],
)
def test_bad_input_is_one_line_exit_2(field_bag: Path, args: list[str], fragment: str) -> None:
    r = vib_twin("identify", str(field_bag), "--system", "cab_seat", *args, check=False)
    assert r.returncode == 2 and r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and fragment in r.stderr, r.stderr


def test_a_field_bag_without_config_needs_system(field_bag: Path, tmp_path: Path) -> None:
    bag = field_bag
    r = vib_twin("identify", str(bag), check=False)
    assert r.returncode == 2 and "--system" in r.stderr
    no_imu = tmp_path / "no_imu"
    vib_twin(
        "simulate", "cab_seat", "--scenario", "broadband_mounts", "--duration", "0.5",
        "--topics", "/cab/mounts", "--out", str(no_imu),
    )  # fmt: skip
    r = vib_twin("identify", str(no_imu), "--system", "cab_seat", check=False)
    assert r.returncode == 2 and "no sensor_msgs/msg/Imu topic" in r.stderr, r.stderr
    doc = json.loads(vib_twin("identify", str(bag), "--system", "cab_seat", "--json").stdout)
    assert any(abs(m["frequency_hz"] - TRUE_F[3]) < 0.01 * TRUE_F[3] for m in doc["modes"])
