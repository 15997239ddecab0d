"""Physical bounds (issue 15): every parameter and every field of every input file has a finite
lower and upper bound beside it in its schema; what lies outside them (1e-300 kg, 1e308 kg, a
displacement of 1e300 m) is refused in one line naming the key, file and line, with exit 2 and
nothing written, by ``vib-twin`` and by the nodes alike; what an in-bounds combination still
cannot be (a table that tips over its isolators, a joint with no static equilibrium, a rig
that diverges) is refused naming the parameters to change, never an internal name.
"""

from __future__ import annotations

import json
import math
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import exe, vib_twin

from vib_twin.config import ParameterKind, ParameterSpec, Schema, coerce, config_dir
from vib_twin.errors import ConfigError, VibTwinError
from vib_twin.excitation.errors import ExcitationFileError
from vib_twin.excitation.measured import COLUMN_BOUNDS, STEP_BOUND, load_base_motion_csv
from vib_twin.models.modes import modal_analysis
from vib_twin.nodes import (
    cab_seat_sim,
    isolation_table_sim,
    joint_rig_sim,
    modal_tracker,
    stage_trajectory,
    vibration_monitor,
    yaw_controller,
)
from vib_twin.nodes.node_help import help_text
from vib_twin.systems import (
    SYSTEMS,
    cab_seat,
    get_system,
    isolation_table,
    load_values,
    reflexion_joint,
)
from vib_twin.systems.base import spec

NUMBERS = (ParameterKind.FLOAT, ParameterKind.FLOAT_ARRAY, ParameterKind.INT)
NODES = (
    cab_seat_sim,
    isolation_table_sim,
    joint_rig_sim,
    modal_tracker,
    stage_trajectory,
    vibration_monitor,
    yaw_controller,
)


def every_schema() -> Iterator[tuple[str, Schema]]:
    """Each twin's parameters and input files, the nodes' own, the sweep's stage scale."""
    for name, system in SYSTEMS.items():
        yield f"{name.value} parameters", system.schema
        for part, schema in system.file_schemas.items():
            yield f"{name.value}: {part}", schema
    for module in NODES:
        assert module.INTERFACE.schema is not None
        yield f"{module.INTERFACE.executable} parameters", module.INTERFACE.schema
    yield "the controller's parameters", reflexion_joint.CONTROLLER_SCHEMA
    yield "the rig's parameters", reflexion_joint.RIG_SCHEMA
    yield "stage_acceleration sweep", Schema([isolation_table.STAGE_ACCELERATION])
    yield "CSV excitation columns", Schema([*COLUMN_BOUNDS.values(), STEP_BOUND])


def numbers(schema: Schema) -> list[ParameterSpec]:
    return [s for s in schema.specs.values() if s.kind in NUMBERS]


def test_every_number_has_finite_bounds_its_default_lies_within() -> None:
    checked = 0
    for where, schema in every_schema():
        for s in numbers(schema):
            low, high = s.minimum, s.maximum
            assert low is not None and high is not None, f"{where}: {s.name} is unbounded"
            assert math.isfinite(low) and math.isfinite(high) and low < high, (where, s)
            text = s.valid_range()
            assert f">= {low:g}" in text or f"> {low:g}" in text, (where, text)
            assert f"<= {high:g}" in text, (where, text)
            assert coerce(s, s.default, where) == s.default, (where, s.name)
            checked += 1
    assert checked > 150  # every twin, node and file: not a handful
    with pytest.raises(ValueError, match="physical bounds"):
        spec("mass", 1.0, "kg", 0.0)  # a number without an upper bound cannot be declared


@pytest.mark.parametrize("name", [s.value for s in SYSTEMS])
def test_packaged_scenarios_lie_within_the_bounds(name: str) -> None:
    """Every value of the packaged scenarios file is read through its schema (loading it is
    the check), each scenario's overrides and planned motion too."""
    system = get_system(name)
    values = load_values(system, None, {})
    for scenario in system.scenario_names(values):
        run = values | {"scenario": scenario}
        if name == "cab_seat":
            cab_seat.CabSeatTwin(run)  # its overrides go through the parameter schema
        elif name == "isolation_table":
            isolation_table.IsolationTableTwin(run).planned_trajectory()
        else:
            reflexion_joint.scenario_from(run)


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [exe("vib-twin"), *args], capture_output=True, text=True, timeout=120, check=False
    )


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (
            ["modes", "cab_seat", "--set", "seat_mass=1e-300"],
            "--set: seat_mass = 1e-300 is invalid; valid: a number >= 1 and <= 500 kg",
        ),
        (
            ["simulate", "cab_seat", "--scenario", "flat_6kmh", "--set", "cab_mass=1e308"],
            "--set: cab_mass = 1e+308 is invalid; valid: a number >= 10 and <= 10000 kg",
        ),
        (
            [
                "simulate",
                "isolation_table",
                "--scenario",
                "raster_scan",
                "--set",
                "table_mass=1e308",
            ],
            "--set: table_mass = 1e+308 is invalid; valid: a number >= 1 and <= 100000 kg",
        ),
        (
            [
                "sweep",
                "cab_seat",
                "--param",
                "mount_stiffness",
                "--values",
                "1e6",
                "1e300",
                "--backend",
                "serial",
            ],
            "--values: mount_stiffness = 1e+300 is invalid; valid: a number or a list of "
            "numbers >= 100 and <= 1e+09 N/m",
        ),
    ],
)
def test_the_issue_s_absurd_values_are_refused_in_one_line_naming_the_key(
    args: list[str], line: str, tmp_path: Path
) -> None:
    out = tmp_path / "bag"
    result = _run(*args, *(["--out", str(out)] if args[0] == "simulate" else []))
    assert result.returncode == 2, result.stderr
    assert result.stderr == f"vib-twin: error: {line}\n" and result.stdout == ""
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_params_file_and_a_scenario_override_are_bounded_alike(tmp_path: Path) -> None:
    config = tmp_path / "p.yaml"
    config.write_text("cab_seat_sim:\n  ros__parameters:\n    mount_damping: -1.0e+300\n")
    result = vib_twin("modes", "cab_seat", "--config", str(config), check=False)
    assert result.returncode == 2 and result.stderr == (
        f"vib-twin: error: {config}: mount_damping = -1e+300 is invalid; valid: a number or a "
        "list of numbers >= 0 and <= 1e+06 N*s/m\n"
    )
    scenarios = yaml.safe_load((config_dir() / "cab_seat_scenarios.yaml").read_text())
    scenarios["operator_on_seat"]["overrides"] = {"operator_mass": 5e3}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scenarios))
    with pytest.raises(ConfigError, match=r"^scenario operator_on_seat: operator_mass = 5000.0 "):
        given = {"scenarios_file": str(path), "scenario": "operator_on_seat"}
        cab_seat.CabSeatTwin(load_values(get_system("cab_seat"), None, given))


def test_a_node_refuses_the_same_value_with_the_same_words(
    refusing_node_env: dict[str, str],
) -> None:
    result = subprocess.run(
        [exe("cab_seat_sim"), "--ros-args", "-p", "seat_mass:=1e308"],
        env=refusing_node_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].endswith(": seat_mass = 1e+308 is invalid; valid: a number >= 1 and <= 500 kg")


def _csv(path: Path, header: str, rows: list[list[float | str]]) -> Path:
    path.write_text(header + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return path


def _rows(n: int, dt: float = 1e-3) -> list[list[float | str]]:
    return [[round(k * dt, 9), 0.0, 0.0, 0.0, 0.0] for k in range(n)]


def test_a_csv_beyond_physical_motion_is_refused_naming_file_line_and_column(
    tmp_path: Path,
) -> None:
    rows = _rows(8)
    rows[1][2] = "1e300"  # line 3 of the file: the header is line 1
    csv = _csv(tmp_path / "mounts.csv", "t,q1,q2,q3,q4", rows)
    out = tmp_path / "bag"
    result = _run("simulate", "cab_seat", "--excitation-file", str(csv), "--out", str(out))
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr == (
        f"vib-twin: error: base-motion file '{csv}', line 3: column q2 = 1e+300 is invalid; "
        "valid: a number >= -10 and <= 10 m\n"
    )
    assert not out.exists()
    acc = _rows(1000)
    acc[500][4] = -5000.0  # m/s^2: ~500 g at a mount
    path = _csv(tmp_path / "acc.csv", "t,a1,a2,a3,a4", acc)
    with pytest.raises(ExcitationFileError, match=r"line 502: column a4 = -5000.0 is invalid"):
        load_base_motion_csv(path)
    fast = _csv(tmp_path / "fast.csv", "t,q1,q2,q3,q4", _rows(8, dt=1e-8))
    with pytest.raises(ExcitationFileError, match=r"line 3: time step 1e-08 s is invalid; "):
        load_base_motion_csv(fast)


def test_the_cab_node_refuses_such_an_excitation_file(
    tmp_path: Path, refusing_node_env: dict[str, str]
) -> None:
    rows = _rows(8)
    rows[5][1] = -1e300
    csv = _csv(tmp_path / "mounts.csv", "t,q1,q2,q3,q4", rows)
    result = subprocess.run(
        [exe("cab_seat_sim"), "--ros-args", "-p", f"excitation_file:={csv}"],
        env=refusing_node_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].endswith(
        f"base-motion file '{csv}', line 7: column q1 = -1e+300 is invalid; "
        "valid: a number >= -10 and <= 10 m"
    )


def _scenarios(tmp_path: Path, name: str, edit: dict[str, object], *path: str) -> Path:
    """The packaged scenarios file of twin ``name`` with ``edit`` made at ``path``."""
    document = yaml.safe_load((config_dir() / f"{name}_scenarios.yaml").read_text())
    node = document
    for key in path:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node.update(edit)
    out = tmp_path / f"{name}_scenarios.yaml"
    out.write_text(yaml.safe_dump(document))
    return out


@pytest.mark.parametrize(
    ("name", "scenario", "edit", "path", "message"),
    [
        ("cab_seat", "flat_6kmh", {"speed": 1e300}, ["flat_6kmh"],
         "scenario 'flat_6kmh': speed = 1e+300 is invalid; valid: a number >= 0.01 and <= 40 m/s"),
        ("cab_seat", "bumps_one_side_4p4kmh", {"height": 1e300}, ["bump_geometry"],
         "bump_geometry: height = 1e+300 is invalid; valid: a number >= 0.001 and <= 0.5 m"),
        ("cab_seat", "broadband_mounts", {"psd": 1e-300}, ["broadband_mounts"],
         "psd = 1e-300 is invalid; valid: a number >= 1e-09 and <= 100 (m/s^2)^2/Hz, or 0"),
        ("isolation_table", "raster_scan", {"mass": 1e300}, ["raster_scan", "masses", "0"],
         "scenario 'raster_scan': masses[0]: mass = 1e+300 is invalid; valid: a number >= "
         "0.001 and <= 100000 kg"),
        ("isolation_table", "raster_scan", {"speed": 1e300}, ["raster_scan", "motion", "scan"],
         "speed = 1e+300 is invalid; valid: a number >= 1e-06 and <= 10 m/s"),
        ("isolation_table", "single_mass_sine", {"amplitude": 1e300},
         ["single_mass_sine", "motion"],
         "amplitude = 1e+300 is invalid; valid: a number >= 1e-06 and <= 20 m"),
        ("isolation_table", "raster_scan", {"lines": 300}, ["raster_scan", "motion"],
         "scenario 'raster_scan': the stage's stage_y reaches 29.8 m from the table's centre; "
         "valid: at most 20"),  # 299 steps of 0.1 m from -0.1 m: off the table
        ("reflexion_joint", "forced_fx", {"force_at_e": [1e300, 0, 0, 0, 0, 0]}, ["forced_fx"],
         "scenario 'forced_fx': force_at_e = [1e+300, 0, 0, 0, 0, 0] is invalid; valid: a "
         "number or a list of numbers (6 values) >= -1e+07 and <= 1e+07 N, N m"),
        ("reflexion_joint", "yaw_test", {"duration": 1e300}, ["yaw_test"],
         "scenario 'yaw_test': duration = 1e+300 is invalid; valid: a number >= 0.001 and "
         "<= 1e+08 s"),
    ],
)  # fmt: skip
def test_scenario_files_beyond_the_bounds_are_refused_naming_file_scenario_and_key(
    tmp_path: Path, name: str, scenario: str, edit: dict[str, object], path: list[str], message: str
) -> None:
    scenarios = _scenarios(tmp_path, name, edit, *path)
    system = get_system(name)
    values = load_values(system, None, {"scenarios_file": str(scenarios), "scenario": scenario})
    with pytest.raises(VibTwinError) as info:
        system.run(values)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_table_that_tips_over_its_isolators_is_refused_naming_what_to_change(
    tmp_path: Path,
) -> None:
    """4,400 kg on four 100 N/m springs (each within its bounds): the isolators' preload tips
    the table; modes and a run refuse it naming the keys, before a bag exists."""
    out = tmp_path / "bag"
    soft = ("--set", "isolator_stiffness=100")
    scenario = ("--scenario", "lcd_inspection_diagonal")
    result = vib_twin(
        "simulate", "isolation_table", *scenario, *soft, "--out", str(out), check=False
    )
    assert result.returncode == 2 and not out.exists()
    line = result.stderr.strip()
    assert "\n" not in line and line.startswith("vib-twin: error: table_roll, table_pitch: no ")
    for key in ("isolator_stiffness", "isolator_x", "isolator_z", "table_mass", "preload"):
        assert key in line, line
    modes = vib_twin("modes", "isolation_table", *soft, check=False)
    assert modes.returncode == 2 and modes.stderr == result.stderr


def test_derived_failures_name_the_parameters_not_internal_quantities() -> None:
    # a model's modal analysis: the DOF without stiffness and what gives it one
    mass, damping = np.eye(2), np.zeros((2, 2))
    stiffness = np.diag([1e4, -1.0])
    with pytest.raises(VibTwinError, match=r"^b: no restoring stiffness .*check b_spring$"):
        modal_analysis(mass, damping, stiffness, ("a", "b"), {"b": "b_spring"})
    cab = get_system("cab_seat")
    with pytest.raises(VibTwinError) as info:
        cab.modes(load_values(cab, None, {"tractor.wheelbase": 0.5}))  # rear axle ahead of CG
    assert "tractor.front_axle_x" in str(info.value) and "tractor.wheelbase" in str(info.value)
    joint = get_system("reflexion_joint")
    with pytest.raises(VibTwinError) as info:
        joint.modes(load_values(joint, None, {"flange_bore": 10.0}))
    assert str(info.value).startswith("no static equilibrium")
    for key in ("flange_bore", "seal_modulus", "internal_pressure", "slider_mass"):
        assert key in str(info.value)
    light = load_values(joint, None, {"slider_mass": 0.1, "duration": 0.05})
    with pytest.raises(VibTwinError) as info:
        for _ in joint.run(light).segments:
            pass
    assert str(info.value).startswith("the rig diverged by t = ")
    for key in ("control_period / substeps = 1e-05 s", "contact_stiffness", "proportional_gain"):
        assert key in str(info.value)


def test_params_lists_every_parameter_and_file_field_with_its_bounds() -> None:
    for name, system in SYSTEMS.items():
        doc = json.loads(vib_twin("params", name.value, "--json").stdout)
        parts = {"parameters": system.schema, **system.file_schemas}
        assert list(doc) == list(parts)
        for part, schema in parts.items():
            listed = {entry["name"]: entry for entry in doc[part]}
            assert list(listed) == list(schema.specs)
            for s in schema.specs.values():
                entry = listed[s.name]
                assert (entry["minimum"], entry["maximum"]) == (s.minimum, s.maximum)
                assert entry["valid"] == s.valid_range() and entry["unit"] == s.unit
        text = vib_twin("params", name.value).stdout
        assert all(s.valid_range() in text for s in system.schema.specs.values())
    assert "vib-twin params SYSTEM" in vib_twin("simulate", "--help").stdout


@pytest.mark.parametrize("module", NODES, ids=lambda m: m.INTERFACE.executable)
def test_a_node_s_help_shows_both_bounds_of_every_number(module: object) -> None:
    interface = module.INTERFACE  # type: ignore[attr-defined]
    text = help_text(interface)
    for s in numbers(interface.schema):
        detail = next(
            line for line in text.splitlines() if line.strip().startswith(s.valid_range())
        )
        assert f"<= {s.maximum:g}" in detail and f"{s.minimum:g}" in detail, detail
