"""vib-twin calibrate --bag: a twin's parameters fitted to measured time histories (issue 16).

The measurements are the model's own: ``simulate --noise-seed`` with hidden parameters
(``--set``), white IMU noise at the twin's stated variances. The fit starts from the
defaults; it must come back to the hidden values within a few % (stiffness) and ~10 %
(damping), and the hidden value must lie within what the intervals state: the estimate's
error within 3 of its standard deviations (the 95 % interval's half-width / 1.96, a 0.3 %
event for an honest one), the sensitivities' and the block bootstrap's alike. Records of a
few seconds: the cab 3 s broadband at 1 kHz, the table 3 s of its diagonal move.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import vib_twin

from vib_twin.bag.cdr import imu_layout
from vib_twin.bag.reader import Bag
from vib_twin.bag.writer import BagWriter

CAB_HIDDEN = {
    "seat_stiffness": 14000.0,  # default 12900
    "seat_damping": 600.0,  # 677
    "mount_stiffness": 3.3e6,  # 3.6935e6
    "mount_damping": 1800.0,  # 1558.7
}
TABLE_HIDDEN = {"isolator_stiffness": 5.0e5, "isolator_damping": 6500.0}  # 5.7e5, 5700
NOISE_SEED = "7"


def hidden_sets(hidden: dict[str, float]) -> list[str]:
    return [a for k, v in hidden.items() for a in ("--set", f"{k}={v}")]


def params(hidden: dict[str, float]) -> list[str]:
    return [a for k in hidden for a in ("--param", k)]


@pytest.fixture(scope="module")
def cab_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("calibrate_bag") / "cab"
    vib_twin("simulate", "cab_seat", "--scenario", "broadband_mounts", "--duration", "3",
             "--noise-seed", NOISE_SEED, *hidden_sets(CAB_HIDDEN), "--out", str(bag))  # fmt: skip
    return bag


@pytest.fixture(scope="module")
def cab_fit(cab_bag: Path) -> dict[str, Any]:
    result = vib_twin("calibrate", "cab_seat", "--bag", str(cab_bag), *params(CAB_HIDDEN),
                      "--json")  # fmt: skip
    return dict(json.loads(result.stdout))


def check_recovered(doc: dict[str, Any], hidden: dict[str, float]) -> None:
    boot = {p["name"]: p for p in doc["fit"]["bootstrap"]["parameters"]}
    for p in doc["parameters"]:
        truth = hidden[p["name"]]
        value = p["value"][0] if isinstance(p["value"], list) else p["value"]
        tolerance = 0.03 if "stiffness" in p["name"] else 0.10
        assert abs(value / truth - 1) < tolerance, (p, truth)
        x, x_true = math.log(p["factor"]), math.log(truth / (value / p["factor"]))
        for lo, hi in (p["factor_ci95"], boot[p["name"]]["factor_ci95"]):
            sd = (math.log(hi) - math.log(lo)) / (2 * 1.96)
            assert abs(x - x_true) < 3 * sd, (p["name"], x, x_true, sd)
        # the two intervals say the same: a bootstrap sd over 50 segments is itself ~10 %
        # uncertain, so within a factor 1.6 (5 of its sd)
        ratio = boot[p["name"]]["ln_factor_sd"] / boot[p["name"]]["sensitivity_ln_factor_sd"]
        assert 1 / 1.6 < ratio < 1.6, (p["name"], ratio)


def test_cab_parameters_are_recovered_from_a_noisy_bag(cab_fit: dict[str, Any]) -> None:
    check_recovered(cab_fit, CAB_HIDDEN)
    assert [p["initial"] for p in cab_fit["parameters"]][0] == 12900.0  # the default start
    assert len(cab_fit["correlation"]) == 4 and cab_fit["condition_number"] > 1


def test_cab_residual_is_the_sensor_noise(cab_fit: dict[str, Any], cab_bag: Path) -> None:
    """At the optimum the residual is what the simulator added: each channel's nrmse is
    the stated noise sd over the channel's measured sd (to the estimator's sampling,
    1 / sqrt(2 N) relative, and the fit's n / N share), where the start was far worse."""
    with Bag(cab_bag) as bag:
        seat, cab = bag.imu("/seat/imu"), bag.imu("/cab/imu")
        recorded = bag.config
    assert recorded is not None
    acc = math.sqrt(recorded["parameters"]["imu.linear_acceleration_variance"])
    gyro = math.sqrt(recorded["parameters"]["imu.angular_velocity_variance"])
    expected = {
        "/seat/imu linear_acceleration.z": acc / seat.linear_acceleration[:, 2].std(),
        "/cab/imu linear_acceleration.z": acc / cab.linear_acceleration[:, 2].std(),
        "/cab/imu angular_velocity.x": gyro / cab.angular_velocity[:, 0].std(),
        "/cab/imu angular_velocity.y": gyro / cab.angular_velocity[:, 1].std(),
    }
    n = seat.stamp_ns.size
    fit = cab_fit["fit"]
    for channel, value in expected.items():
        assert fit["nrmse"][channel] == pytest.approx(value, rel=5 / math.sqrt(2 * n)), channel
        assert fit["nrmse_initial"][channel] > fit["nrmse"][channel]
    assert (
        fit["nrmse_initial"]["/seat/imu linear_acceleration.z"]
        > 3 * expected["/seat/imu linear_acceleration.z"]
    )


@pytest.fixture(scope="module")
def table_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("calibrate_bag") / "table"
    vib_twin("simulate", "isolation_table", "--scenario", "lcd_inspection_diagonal",
             "--duration", "3", "--noise-seed", NOISE_SEED, *hidden_sets(TABLE_HIDDEN),
             "--out", str(bag))  # fmt: skip
    return bag


def test_table_isolators_are_recovered_from_a_stage_move(table_bag: Path) -> None:
    bag = table_bag
    out = bag.parent / "table_params.yaml"
    doc = json.loads(
        vib_twin(
            "calibrate",
            "isolation_table",
            "--bag",
            str(bag),
            *params(TABLE_HIDDEN),
            "--json",
            "--out",
            str(out),
        ).stdout  # fmt: skip
    )
    check_recovered(doc, TABLE_HIDDEN)
    assert set(doc["fit"]["nrmse"]) == {
        f"/table/imu {f}.{a}" for f in ("linear_acceleration", "angular_velocity") for a in "xyz"
    }
    # --out: the whole set with the fitted values, as `modes --config` takes it
    modes = vib_twin("modes", "isolation_table", "--config", str(out), "--json")
    assert json.loads(modes.stdout)["modes"]
    import yaml

    written = yaml.safe_load(out.read_text())
    section = next(iter(written.values()))["ros__parameters"]
    assert section["isolator_stiffness"] == pytest.approx(doc["parameters"][0]["value"])


def without(bag: Path, topic: str, to: Path) -> Path:
    """A copy of ``bag`` without ``topic``'s messages."""
    with Bag(bag) as source, BagWriter(to) as writer:
        for connection, ns, raw in source.raw():
            if connection.topic != topic:
                writer.add_topic(connection.topic, connection.msgtype)
                writer.write(connection.topic, ns, bytes(raw))
    return to


def factors(system: str, bag: Path, *args: str) -> list[tuple[float, float]]:
    """Each fitted factor and the standard deviation of its ln (the 95 % interval / 3.92)."""
    result = vib_twin("calibrate", system, "--bag", str(bag), *args, "--bootstrap", "0", "--json")
    return [
        (p["factor"], math.log(p["factor_ci95"][1] / p["factor_ci95"][0]) / (2 * 1.96))
        for p in json.loads(result.stdout)["parameters"]
    ]


def test_a_field_bag_and_the_stage_setpoints_give_the_same_fit(
    cab_bag: Path, table_bag: Path, tmp_path: Path
) -> None:
    """Without /vib_twin/config the start is the command's set, as it is with one (the
    recorded set is the hidden truth); without the latched trajectory the stage setpoints
    drive the table, Hermite knots through their positions and velocities (the planned
    trajectory's cubic: knots one in 10 samples, within a tenth of the fit's sd)."""
    field = without(cab_bag, "/vib_twin/config", tmp_path / "field")
    one = ("--param", "seat_stiffness")
    assert factors("cab_seat", field, *one) == factors("cab_seat", cab_bag, *one)
    setpoints = without(table_bag, "/xy_stage/trajectory", tmp_path / "setpoints")
    fitted = factors("isolation_table", setpoints, *params(TABLE_HIDDEN))
    planned = factors("isolation_table", table_bag, *params(TABLE_HIDDEN))
    for (f, _), (f0, sd) in zip(fitted, planned, strict=True):
        assert abs(math.log(f / f0)) < 0.1 * sd, (f, f0, sd)


# ------------------------------------------------------------------ bad input


def refused(tmp_path: Path, *args: str, says: tuple[str, ...]) -> None:
    out = tmp_path / "never.yaml"
    result = vib_twin(*args, "--out", str(out), check=False)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    for fragment in says:
        assert fragment in result.stderr, result.stderr
    assert not out.exists()


def test_a_bag_without_the_input_topic_is_refused_naming_it(cab_bag: Path, tmp_path: Path) -> None:
    bag = without(cab_bag, "/cab/mounts", tmp_path / "no_mounts")
    refused(tmp_path, "calibrate", "cab_seat", "--bag", str(bag), "--param", "seat_stiffness",
            says=("has no /cab/mounts", "needs /cab/mounts"))  # fmt: skip


def test_a_non_finite_sample_is_refused(cab_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / "nan"
    offset = imu_layout("seat_link").dtype.fields["linear_acceleration"][1] + 16
    seen = 0
    with Bag(cab_bag) as source, BagWriter(bag) as writer:
        for connection, ns, raw in source.raw():
            data = bytes(raw)
            if connection.topic == "/seat/imu":
                if seen == 100:
                    data = data[:offset] + struct.pack("<d", math.nan) + data[offset + 8 :]
                seen += 1
            writer.add_topic(connection.topic, connection.msgtype)
            writer.write(connection.topic, ns, data)
    refused(tmp_path, "calibrate", "cab_seat", "--bag", str(bag), "--param", "seat_stiffness",
            says=("/seat/imu message 100", "linear_acceleration.z is nan"))  # fmt: skip


def test_bad_options_are_refused(cab_bag: Path, tmp_path: Path) -> None:
    bag = str(cab_bag)
    refused(tmp_path, "calibrate", "cab_seat", "--bag", bag, "--param", "seat_stiff",
            says=("--param 'seat_stiff'", "not a parameter"))  # fmt: skip
    refused(tmp_path, "calibrate", "cab_seat", "--param", "seat_stiffness",
            says=("--modes", "--bag"))  # fmt: skip
    modes = tmp_path / "m.yaml"
    modes.write_text("modes: [{frequency_hz: 4.3}]\n")
    refused(tmp_path, "calibrate", "cab_seat", "--bag", bag, "--modes", str(modes),
            "--param", "seat_stiffness", says=("not allowed with",))  # fmt: skip
    refused(tmp_path, "calibrate", "isolation_table", "--bag", bag, "--param",
            "isolator_stiffness", says=("recorded by cab_seat",))  # fmt: skip
    # a parameter the outputs do not depend on (the stated noise variance): rank 1 of 2
    refused(tmp_path, "calibrate", "cab_seat", "--bag", bag, "--param", "seat_stiffness",
            "--param", "imu.linear_acceleration_variance",
            says=("rank 1", "cannot tell apart imu.linear_acceleration_variance"))  # fmt: skip
    refused(tmp_path, "calibrate", "cab_seat", "--bag", bag, "--param", "seat_stiffness",
            "--jobs", "0", "--backend", "process", says=("--jobs",))  # fmt: skip


def test_the_process_backend_gives_the_serial_fit(cab_bag: Path, cab_fit: dict[str, Any]) -> None:
    """The model runs spread over a process pool: the same runs, the same numbers."""
    doc = json.loads(
        vib_twin(
            "calibrate",
            "cab_seat",
            "--bag",
            str(cab_bag),
            *params(CAB_HIDDEN),
            "--json",
            "--backend",
            "process",
            "--jobs",
            "2",
        ).stdout  # fmt: skip
    )
    for a, b in zip(doc["parameters"], cab_fit["parameters"], strict=True):
        assert a["factor"] == pytest.approx(b["factor"], rel=1e-12)
    assert np.allclose(doc["correlation"], cab_fit["correlation"], rtol=1e-9, atol=1e-12)
