"""Command-line options that set a parameter are refused under the option the user typed
(issue 15): ``--duration``, ``--scenario``, ``--excitation-file``, ``--basquin-exponent``,
an empty path; and a run too short to hold the samples its twin needs is refused in one
line naming ``--duration`` (or the ``duration`` parameter) and its minimum, for every twin,
every scenario kind, the sweep and the nodes."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from conftest import exe, vib_twin

from vib_twin.bag.reader import Bag
from vib_twin.nodes.node_help import parameter_lines
from vib_twin.systems import SYSTEMS

CAB_RATE = "2 samples at rate_hz = 1000 Hz"
TABLE_RATE = CAB_RATE
FREE_RATE = "2 samples at output_rate = 10000 Hz"
YAW_RATE = "2 samples at control_period = 0.0001 s"
BROADBAND = "its lowest harmonic, 1/duration, in broadband_mounts's band"


def _displacement_csv(tmp_path: Path, rows: int = 50) -> Path:
    """Mount displacements on the 1 kHz grid (the cab's rate_hz)."""
    path = tmp_path / "motion.csv"
    lines = ["t,q1,q2,q3,q4", *(f"{k * 0.001:.3f},0,0,0,0" for k in range(rows))]
    path.write_text("\n".join(lines) + "\n")
    return path


def _one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def test_too_short_duration_names_the_option_and_its_minimum(tmp_path: Path) -> None:
    """The issue's case, as a process: one line naming --duration, the value, the minimum
    and what 0 does; exit 2, no bag."""
    out = tmp_path / "bag"
    result = subprocess.run(
        [exe("vib-twin"), "simulate", "cab_seat", "--scenario", "flat_6kmh"]
        + ["--duration", "0.0001", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert _one_error_line(result.stderr) == (
        "vib-twin: error: --duration 0.0001 s is too short: cab_seat needs at least 0.001 s "
        f"({CAB_RATE}); --duration 0 runs the whole scenario"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    ("twin", "source", "duration", "minimum"),
    [
        ("cab_seat", "bumps_both_sides_4p4kmh", "1e-9", f"0.001 s ({CAB_RATE})"),
        ("cab_seat", "iso8608_class_c", "0.0001", f"0.001 s ({CAB_RATE})"),
        ("cab_seat", "broadband_mounts", "0.001", f"0.02 s ({BROADBAND}"),
        ("cab_seat", "broadband_mounts", "0.0199", f"0.02 s ({BROADBAND}"),
        ("cab_seat", "csv", "0.0001", f"0.001 s ({CAB_RATE})"),
        ("cab_seat", "csv", "0.0004", f"0.001 s ({CAB_RATE})"),
        ("isolation_table", "single_mass_sine", "1e-9", f"0.001 s ({TABLE_RATE})"),
        ("isolation_table", "raster_scan", "0.0001", f"0.001 s ({TABLE_RATE})"),
        ("reflexion_joint", "free_response", "1e-9", f"0.0001 s ({FREE_RATE})"),
        ("reflexion_joint", "forced_fx", "5e-5", f"0.0001 s ({FREE_RATE})"),
        ("reflexion_joint", "yaw_test", "1e-9", f"0.0001 s ({YAW_RATE})"),
    ],
)
def test_every_twin_and_scenario_kind_refuses_a_run_too_short_by_option(
    tmp_path: Path, twin: str, source: str, duration: str, minimum: str
) -> None:
    out = tmp_path / "bag"
    given = (
        ["--excitation-file", str(_displacement_csv(tmp_path))]
        if source == "csv"
        else ["--scenario", source]
    )
    result = vib_twin(
        "simulate", twin, *given, "--duration", duration, "--out", str(out), check=False
    )
    assert result.returncode == 2
    line = _one_error_line(result.stderr)
    assert line.startswith(f"vib-twin: error: --duration {float(duration):g} s is too short: ")
    assert f"{twin} needs at least {minimum}" in line
    assert line.endswith("; --duration 0 runs the whole scenario")
    assert not out.exists()


@pytest.mark.parametrize(
    ("twin", "source", "topic", "step"),
    [
        ("cab_seat", "bumps_one_side_4p4kmh", "/seat/imu", 0.001),
        ("cab_seat", "flat_6kmh", "/seat/imu", 0.001),
        ("cab_seat", "csv", "/seat/imu", 0.001),
        ("isolation_table", "lcd_inspection_diagonal", "/table/imu", 0.001),
        ("reflexion_joint", "free_response", "/rig/joint_states", 1e-4),
        ("reflexion_joint", "forced_fz", "/rig/joint_states", 1e-4),
        ("reflexion_joint", "yaw_test", "/rig/actuator_state", 1e-4),
    ],
)
@pytest.mark.parametrize("steps", [1, 2])
def test_runs_of_one_and_two_steps_are_written_whole(
    tmp_path: Path, twin: str, source: str, topic: str, step: float, steps: int
) -> None:
    """The minimum itself runs: a run of one step holds 2 samples, of two steps 3."""
    out = tmp_path / "bag"
    given = (
        ["--excitation-file", str(_displacement_csv(tmp_path))]
        if source == "csv"
        else ["--scenario", source]
    )
    duration = f"{steps * step:g}"
    vib_twin("simulate", twin, *given, "--duration", duration, "--out", str(out))
    with Bag(out) as bag:
        assert bag.count(topic) == steps + 1


def test_a_broadband_record_of_one_period_of_its_band_edge_runs(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    vib_twin("simulate", "cab_seat", "--scenario", "broadband_mounts", "--duration", "0.02",
             "--out", str(out))  # fmt: skip
    with Bag(out) as bag:
        assert bag.count("/seat/imu") == 21


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["simulate", "cab_seat", "--scenario", "flat_6kmh", "--set", "duration=1e-4"],
            "duration = 0.0001 is too short: cab_seat needs at least 0.001 s",
        ),
        (
            ["simulate", "isolation_table", "--scenario", "single_mass_sine"]
            + ["--set", "duration=1e-9"],
            "duration = 1e-09 is too short: isolation_table needs at least 0.001 s",
        ),
        (
            ["sweep", "isolation_table", "--param", "table_mass", "--values", "100"]
            + ["--backend", "serial", "--set", "duration=1e-9"],
            "duration = 1e-09 is too short: isolation_table needs at least 0.001 s",
        ),
        (
            ["sweep", "cab_seat", "--param", "mount_stiffness", "--values", "1e6"]
            + ["--backend", "serial", "--set", "duration=1e-4"],
            "duration = 0.0001 is too short: cab_seat needs at least 0.001 s",
        ),
    ],
)
def test_a_duration_set_as_a_parameter_is_named_as_the_parameter(
    tmp_path: Path, args: list[str], message: str
) -> None:
    out = ["--out", str(tmp_path / "bag")] if args[0] == "simulate" else []
    result = vib_twin(*args, *out, check=False)
    assert result.returncode == 2
    line = _one_error_line(result.stderr)
    assert message in line and line.endswith("; duration = 0 runs the whole scenario")
    assert "--duration" not in line and not (tmp_path / "bag").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "1e9"])
def test_a_duration_out_of_range_names_the_option_and_the_range(tmp_path: Path, value: str) -> None:
    out = tmp_path / "bag"
    result = vib_twin("simulate", "reflexion_joint", "--scenario", "yaw_test", "--duration",
                      value, "--out", str(out), check=False)  # fmt: skip
    assert result.returncode == 2
    line = _one_error_line(result.stderr)
    assert line.startswith(f"vib-twin: error: --duration {float(value)!r} is invalid; valid: ")
    assert "or 0 (the whole scenario)" in line and "--set" not in line
    assert not out.exists()


def test_an_excitation_file_for_a_twin_without_them_says_which_twin_takes_them(
    tmp_path: Path,
) -> None:
    """The issue's case, as a process: no --set was given, so none is named."""
    out = tmp_path / "bag"
    result = subprocess.run(
        [exe("vib-twin"), "simulate", "isolation_table"]
        + ["--excitation-file", str(_displacement_csv(tmp_path)), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert _one_error_line(result.stderr) == (
        "vib-twin: error: --excitation-file does not apply to isolation_table: "
        "only cab_seat takes it"
    )
    assert not out.exists()
    joint = vib_twin("simulate", "reflexion_joint", "--excitation-file",
                     str(_displacement_csv(tmp_path)), "--out", str(out), check=False)  # fmt: skip
    assert joint.returncode == 2
    assert "--excitation-file does not apply to reflexion_joint" in joint.stderr


@pytest.mark.parametrize(
    ("verb", "twin"),
    [
        ("simulate", "cab_seat"),
        ("simulate", "isolation_table"),
        ("simulate", "reflexion_joint"),
        ("sweep", "cab_seat"),
        ("sweep", "isolation_table"),
    ],
)
@pytest.mark.parametrize("name", ["moon_road", ""])
def test_an_unknown_scenario_names_the_option_and_the_scenarios(
    tmp_path: Path, verb: str, twin: str, name: str
) -> None:
    system = SYSTEMS[next(s for s in SYSTEMS if s.value == twin)]()
    out = tmp_path / "bag"
    rest = (
        ["--out", str(out)]
        if verb == "simulate"
        else ["--param", "mount_stiffness" if twin == "cab_seat" else "table_mass"]
        + ["--values", "1e6", "--backend", "serial"]
    )
    result = vib_twin(verb, twin, "--scenario", name, *rest, check=False)
    assert result.returncode == 2
    valid = ", ".join(system.scenario_names(system.schema.defaults()))
    assert _one_error_line(result.stderr) == (
        f"vib-twin: error: --scenario {name!r} is not a scenario of {twin}; valid: {valid}"
    )
    assert not out.exists()


def test_unknown_topics_name_the_option(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    result = vib_twin("simulate", "cab_seat", "--scenario", "flat_6kmh", "--topics", "/nope",
                      "--out", str(out), check=False)  # fmt: skip
    assert result.returncode == 2
    assert _one_error_line(result.stderr).startswith("vib-twin: error: --topics ['/nope']")
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "argument"),
    [
        (["simulate", "cab_seat", "--excitation-file", ""], "--excitation-file"),
        (["modes", "cab_seat", "--config", ""], "--config"),
        (["simulate", "cab_seat", "--scenario", "flat_6kmh", "--duration", "long"], "--duration"),
    ],
)
def test_a_bad_option_value_is_one_line_naming_the_argument(
    tmp_path: Path, args: list[str], argument: str
) -> None:
    """An empty path is refused (as a path it is the current directory), and argparse's
    own refusals are one line too."""
    out = ["--out", str(tmp_path / "bag")] if args[0] == "simulate" else []
    result = subprocess.run([exe("vib-twin"), *args, *out], capture_output=True, text=True,
                            timeout=120)  # fmt: skip
    assert result.returncode == 2
    line = _one_error_line(result.stderr)
    assert line.startswith(f"vib-twin {args[0]}: error: argument {argument}: ")
    assert line.endswith(f"(see vib-twin {args[0]} --help)")
    assert not (tmp_path / "bag").exists()


@pytest.mark.parametrize("value", ["-3", "0", "nan", "100"])
def test_a_basquin_exponent_out_of_range_is_refused_before_the_bag_is_read(
    tmp_path: Path, value: str
) -> None:
    result = vib_twin("analyze", str(tmp_path / "missing"), "--basquin-exponent", value,
                      check=False)  # fmt: skip
    assert result.returncode == 2
    assert _one_error_line(result.stderr).startswith(
        f"vib-twin: error: --basquin-exponent {float(value)!r} is invalid; valid: a number >= 1 "
        "and <= 30"
    )


@pytest.mark.parametrize(
    ("twin", "scenario", "message"),
    [
        ("cab_seat", "flat_6kmh", "--basquin-exponent does not apply to cab_seat bags"),
        ("isolation_table", "single_mass_sine", "--basquin-exponent does not apply to "),
        ("reflexion_joint", "free_response", "--basquin-exponent applies to yaw-test bags"),
    ],
)
def test_a_basquin_exponent_for_a_bag_without_fatigue_is_named_not_ignored(
    tmp_path: Path, twin: str, scenario: str, message: str
) -> None:
    bag = tmp_path / "bag"
    vib_twin("simulate", twin, "--scenario", scenario, "--duration", "0.01", "--out", str(bag))
    result = vib_twin("analyze", str(bag), "--basquin-exponent", "4", check=False)
    assert result.returncode == 2
    assert message in _one_error_line(result.stderr)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--max-deg", "1e300"], "--max-deg 1e+300 is invalid; valid: a number > 0 and <= 180 deg"),
        (["--max-deg", "-1"], "--max-deg -1.0 is invalid; valid: a number > 0 and <= 180 deg"),
        (
            ["--step-deg", "1e-300"],
            "--step-deg 1e-300 is invalid for --max-deg 10; valid: a number >= 0.002 (at most "
            "10001 angles) and <= 10 deg",
        ),
        (["--step-deg", "nan"], "--step-deg nan is invalid for --max-deg 10; valid: "),
        (["--step-deg", "11"], "--step-deg 11.0 is invalid for --max-deg 10; valid: "),
    ],
)
def test_restoring_moment_angles_out_of_range_name_the_option(
    args: list[str], message: str
) -> None:
    """Was a numpy 'Maximum allowed size exceeded' traceback for a huge or tiny value."""
    result = vib_twin("restoring-moment", *args, check=False)
    assert result.returncode == 2 and result.stdout == ""
    assert _one_error_line(result.stderr).startswith(f"vib-twin: error: {message}")


def test_help_says_duration_0_runs_the_whole_scenario() -> None:
    text = vib_twin("simulate", "--help", check=False).stdout
    assert "0 (the default) runs the whole scenario" in " ".join(text.split())
    for system in SYSTEMS.values():
        detail = parameter_lines(system.schema.specs["duration"])[1]
        assert "or 0 (the whole scenario)" in detail and "at least 2 samples" in detail


@pytest.mark.parametrize(
    ("node", "duration", "minimum"),
    [
        ("cab_seat_sim", "0.0001", f"cab_seat needs at least 0.001 s ({CAB_RATE})"),
        ("isolation_table_sim", "0.0001", f"isolation_table needs at least 0.001 s ({TABLE_RATE})"),
        ("joint_rig_sim", "1e-05", f"reflexion_joint needs at least 0.0001 s ({YAW_RATE})"),
    ],
)
def test_a_node_refuses_a_duration_too_short_naming_the_parameter(
    refusing_node_env: dict[str, str], node: str, duration: str, minimum: str
) -> None:
    """Before it starts: the same check as simulate's, the words naming the parameter."""
    result = subprocess.run(
        [exe(node), "--ros-args", "-p", f"duration:={duration}"],
        env=refusing_node_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert _one_error_line(result.stderr) == (
        f"error: duration = {duration} is too short: {minimum}; duration = 0 runs the whole "
        "scenario"
    )
