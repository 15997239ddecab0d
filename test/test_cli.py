"""The ``vib-twin`` command, checked against physics (in this process; as a process where exit
status, pipes or signals are what is tested)."""

from __future__ import annotations

import io
import json
import subprocess
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from conftest import exe, vib_twin
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from seed000 import MOUNTS_XY, XC, YC, appendix_matrices


def read_mcap(bag: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = defaultdict(list)
    (path,) = bag.glob("*.mcap")
    with path.open("rb") as f:
        for _, channel, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            out[channel.topic].append(msg)
    return out


def independent_frequencies(k: float, c: float, ms: float = 18.0, ks: float = 12.9e3) -> Any:
    mass, _, stiffness = appendix_matrices(k=k, c=c, ms=ms, ks=ks)
    return np.sqrt(np.sort(scipy.linalg.eigvals(stiffness, mass).real)) / (2 * np.pi)


@pytest.mark.parametrize(
    ("sets", "k", "ms", "ks"),
    [
        ([], 3693.5e3, 18.0, 12.9e3),
        (["--set", "mount_stiffness=1.7e6"], 1.7e6, 18.0, 12.9e3),
        (["--set", "seat_mass=30", "--set", "seat_stiffness=20000"], 3693.5e3, 30.0, 20e3),
        (["--set", "operator_mass=51"], 3693.5e3, 69.0, 12.9e3),
    ],
)
def test_modes_json_agrees_with_appendix_eigen_solution(
    sets: list[str], k: float, ms: float, ks: float
) -> None:
    doc = json.loads(vib_twin("modes", "cab_seat", "--json", *sets).stdout)
    assert doc["system"] == "cab_seat"
    got = [m["frequency_hz"] for m in doc["modes"]]
    assert got == sorted(got)
    np.testing.assert_allclose(got, independent_frequencies(k, 1558.7, ms, ks), rtol=5e-3)
    for m in doc["modes"]:
        assert set(m["shape"]) == {"cab_z", "cab_roll", "cab_pitch", "seat_z"}
        assert 0.0 < m["damping_ratio"] < 1.0


def test_modes_text_prints_table2_side_by_side() -> None:
    out = vib_twin("modes", "cab_seat").stdout
    for label, paper in [
        ("seat vertical", "2.18"),
        ("cab rolling", "16.12"),
        ("cab pitching", "22.87"),
        ("cab vertical", "34.87"),
    ]:
        line = next(ln for ln in out.splitlines() if ln.strip().startswith(label))
        assert paper in line and "%" in line
    with_operator = vib_twin("modes", "cab_seat", "--set", "operator_mass=51").stdout
    seat = next(ln for ln in with_operator.splitlines() if "seat vertical" in ln)
    error = float(seat.split()[-1].rstrip("%"))
    assert abs(error) < 1.0  # 69 kg seated mass reproduces the measured 2.18 Hz


def test_bad_set_exits_2_with_one_line() -> None:
    """As a process: the installed console script's exit status and its whole stderr."""
    result = subprocess.run([exe("vib-twin"), "modes", "cab_seat", "--set", "cab_mass=-5"],
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cab_mass" in lines[0] and "-5" in lines[0]


def _piecewise_linear_solution(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Independent route: the appendix matrices, solve_ivp interval by interval on the
    CSV's piecewise-linear base displacement (the mount forces of eqs. 1-4)."""
    mass, damping, stiffness = appendix_matrices()
    dirs = np.array([[1.0, y - YC, -(x - XC), 0.0] for x, y in MOUNTS_XY]).T
    kb, cb = 3693.5e3 * dirs, 1558.7 * dirs
    dt = t[1] - t[0]
    minv = np.linalg.inv(mass)
    x = np.concatenate([np.linalg.solve(stiffness, kb @ q[0]), np.zeros(4)])
    out = [x]
    for k in range(len(t) - 1):
        slope = (q[k + 1] - q[k]) / dt

        def rhs(time: float, s: np.ndarray, k: int = k, slope: np.ndarray = slope) -> Any:
            qt = q[k] + slope * (time - t[k])
            force = kb @ qt + cb @ slope - damping @ s[4:] - stiffness @ s[:4]
            return np.concatenate([s[4:], minv @ force])

        x = scipy.integrate.solve_ivp(
            rhs, (t[k], t[k + 1]), x, method="DOP853", rtol=1e-10, atol=1e-13
        ).y[:, -1]
        out.append(x)
    return np.array(out)


def test_displacement_csv_simulation_matches_independent_solution(tmp_path: Path) -> None:
    fs_csv = 250.0
    t = np.arange(int(2.0 * fs_csv) + 1) / fs_csv
    rng = np.random.default_rng(11)
    # smooth-ish random mount motion, a few mm, different at each mount
    q = np.cumsum(rng.normal(scale=3e-4, size=(t.size, 4)), axis=0)
    q -= q[0]
    csv = tmp_path / "mounts.csv"
    rows = "\n".join(",".join(f"{v:.12e}" for v in (ti, *qi)) for ti, qi in zip(t, q, strict=True))
    csv.write_text("t,q1,q2,q3,q4\n" + rows + "\n")
    bag = tmp_path / "csv_run"
    vib_twin("simulate", "cab_seat", "--excitation-file", str(csv), "--out", str(bag))
    joints = read_mcap(bag)["/cab/joint_states"]
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in joints])
    assert stamps[1] - stamps[0] == pytest.approx(1e-3)  # simulated at rate_hz = 1 kHz
    position = np.array([m.position for m in joints])
    velocity = np.array([m.velocity for m in joints])
    reference = _piecewise_linear_solution(t, q)
    at_csv = np.round(t * 1000).astype(int)  # model samples at the CSV's sample times
    for i in range(4):
        scale = np.abs(reference[:, i]).max()
        np.testing.assert_allclose(position[at_csv, i], reference[:, i], atol=1e-6 * scale)
        vscale = np.abs(reference[:, 4 + i]).max()
        np.testing.assert_allclose(velocity[at_csv, i], reference[:, 4 + i], atol=1e-6 * vscale)
    # the CSV's mount motion is what the bag says the mounts did
    mounts = np.array([m.position for m in read_mcap(bag)["/cab/mounts"]])
    np.testing.assert_allclose(mounts[at_csv], q, atol=1e-15)


@pytest.mark.parametrize(
    ("content", "fragments"),
    [
        ("t,q1,q2,q3\n0,0,0,0\n", ["t,q1,q2,q3,q4", "line 1"]),
        ("t,q1,q2,q3,q4\n0,0,0,0,0\n0.001,0,abc,0,0\n", ["line 3", "'abc'"]),
        (
            "t,q1,q2,q3,q4\n" + "".join(f"{t},0,0,0,0\n" for t in (0, 0.001, 0.003, 0.004, 0.005)),
            ["line 4"],
        ),
        ("", ["empty"]),
    ],
)
def test_bad_csv_gets_file_and_line(tmp_path: Path, content: str, fragments: list[str]) -> None:
    csv = tmp_path / "bad.csv"
    csv.write_text(content)
    result = vib_twin(
        "simulate",
        "cab_seat",
        "--excitation-file",
        str(csv),
        "--out",
        str(tmp_path / "b"),
        check=False,
    )
    assert result.returncode == 2, result.stderr
    assert "bad.csv" in result.stderr
    for fragment in fragments:
        assert fragment in result.stderr, result.stderr
    assert not (tmp_path / "b").exists()


def test_analyze_reports_total_power_and_iso_metrics(tmp_path: Path) -> None:
    bag = tmp_path / "bumps"
    vib_twin(
        "simulate",
        "cab_seat",
        "--scenario",
        "bumps_both_sides_4p4kmh",
        "--out",
        str(bag),
        "--duration",
        "12",
    )
    doc = json.loads(vib_twin("analyze", str(bag), "--json").stdout)
    seat = doc["topics"]["/seat/imu"]["linear_acceleration"]["z"]
    # total power 0-50 Hz of a zero-mean signal whose content is below 50 Hz is its variance
    msgs = read_mcap(bag)["/seat/imu"]
    az = np.array([m.linear_acceleration.z for m in msgs])
    assert seat["total_power_0_50hz"] == pytest.approx(np.var(az), rel=0.05)
    assert seat["rms"] == pytest.approx(np.std(az), rel=1e-9)
    psd = seat["psd_0_50hz"]
    assert psd["frequency_hz"][-1] <= 50.0 and len(psd["psd"]) == len(psd["frequency_hz"])
    # the Welch PSD integrates to about the same power for this record (Parseval, roughly:
    # Welch tapers the ends of a transient record)
    area = np.trapezoid(psd["psd"], psd["frequency_hz"])
    assert area == pytest.approx(seat["total_power_0_50hz"], rel=0.5)
    iso = doc["seat_vertical_iso2631"]
    assert 0 < iso["a_w"] < seat["rms"]  # Wk attenuates the sub-Hz bump passage
    assert iso["mtvv"] >= iso["a_w"]
    assert iso["verdict"] in {"below action value", "above action value", "above limit value"}
    assert doc["system"] == "cab_seat" and doc["scenario"] == "bumps_both_sides_4p4kmh"


def test_sweep_reproduces_the_papers_trends_under_broadband_excitation() -> None:
    doc = json.loads(
        vib_twin(
            "sweep",
            "cab_seat",
            "--param",
            "mount_stiffness",
            "--values",
            "0.5e6",
            "1.7e6",
            "5e6",
            "--scenario",
            "broadband_mounts",
            "--json",
            "--set",
            "rate_hz=400",
        ).stdout
    )
    cab = [p["cab_z_total_power"] for p in doc["points"]]
    assert cab[0] < cab[1] < cab[2]  # paper 4.1(1): cab power rises with stiffness
    doc = json.loads(
        vib_twin(
            "sweep",
            "cab_seat",
            "--param",
            "mount_damping",
            "--values",
            "800",
            "1558.7",
            "6000",
            "--scenario",
            "broadband_mounts",
            "--json",
            "--set",
            "rate_hz=400",
        ).stdout
    )
    seat = [p["seat_z_total_power"] for p in doc["points"]]
    cab = [p["cab_z_total_power"] for p in doc["points"]]
    assert seat[0] > seat[1] > seat[2] and cab[0] > cab[1] > cab[2]  # 4.2: both fall
    assert doc["best"]["value"] == 6000


def test_sweep_refuses_unknown_parameter() -> None:
    result = vib_twin("sweep", "cab_seat", "--param", "tyre_colour", "--values", "1", check=False)
    assert result.returncode == 2
    assert "tyre_colour" in result.stderr and "mount_stiffness" in result.stderr


@pytest.mark.parametrize(
    "run",
    [
        ["cab_seat", "--scenario", "bumps_both_sides_4p4kmh", "--duration", "0.2"],  # batch path
        ["reflexion_joint", "--scenario", "yaw_test", "--duration", "0.01"],  # streamed path
    ],
)
def test_simulate_never_overwrites_a_bag_without_force(tmp_path: Path, run: list[str]) -> None:
    out = tmp_path / "run"
    vib_twin("simulate", *run, "--out", str(out))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    refused = vib_twin("simulate", *run, "--out", str(out), check=False)
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        f"vib-twin: error: output bag {out} already exists; pass --force to overwrite it, or "
        "choose another path"
    ]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # untouched
    vib_twin("simulate", *run, "--out", str(out), "--force")
    assert sorted(p.name for p in out.iterdir()) == sorted(before)
    (data,) = [b for name, b in before.items() if name.endswith(".mcap")]
    first = make_reader(io.BytesIO(data)).get_summary()
    assert first is not None
    assert set(read_mcap(out)) == {c.topic for c in first.channels.values()}  # a new whole bag


def test_output_into_a_closed_pipe_ends_quietly() -> None:
    """`vib-twin modes cab_seat | head -1`: the reader may go before the writer is done."""
    import os

    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader has gone before the first line
    try:
        result = subprocess.run([exe("vib-twin"), "modes", "cab_seat"], stdout=write_end,
                                stderr=subprocess.PIPE, text=True, timeout=120)  # fmt: skip
    finally:
        os.close(write_end)
    assert result.returncode == 141  # 128 + SIGPIPE, as a shell reports a piped command
    assert result.stderr == ""  # no traceback
