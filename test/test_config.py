"""Configuration files and validation: the packaged params file, bad keys and values."""

from __future__ import annotations

from pathlib import Path

import pytest

from vib_twin.config import config_dir, load_params_file, parse_overrides
from vib_twin.errors import ConfigError
from vib_twin.systems import SYSTEMS, get_system, load_values
from vib_twin.systems.base import params_file_values


@pytest.mark.parametrize("name", [s.value for s in SYSTEMS])
def test_packaged_params_file_matches_schema_defaults(name: str) -> None:
    # The YAML users edit and the defaults a node uses without it must be the same numbers.
    system = get_system(name)
    file_values = params_file_values(system, config_dir() / system.params_file)
    assert set(file_values) == set(system.schema.specs)
    checked = system.schema.check(file_values, "packaged")
    assert checked == system.schema.defaults()


def test_unknown_key_gets_did_you_mean(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("cab_seat_sim:\n  ros__parameters:\n    mount_stifness: 1.0e6\n")
    with pytest.raises(ConfigError) as err:
        load_values(get_system("cab_seat"), f, {})
    msg = str(err.value)
    assert str(f) in msg and "mount_stifness" in msg and "did you mean 'mount_stiffness'" in msg


@pytest.mark.parametrize(
    ("override", "fragments"),
    [
        ({"cab_mass": -3.0}, ["cab_mass", "-3.0", ">= 10 and <= 10000 kg"]),
        ({"cab_mass": 1e308}, ["cab_mass", "1e+308", ">= 10 and <= 10000 kg"]),
        ({"rate_hz": "fast"}, ["rate_hz", "'fast'", "a number"]),
        ({"mount_stiffness": [1e6, 2e6]}, ["mount_stiffness", "2 values"]),
        ({"real_time_factor": float("inf")}, ["real_time_factor", "inf"]),
    ],
)
def test_bad_values_name_key_value_and_range(override: dict, fragments: list[str]) -> None:
    system = get_system("cab_seat")
    with pytest.raises(ConfigError) as err:
        system.modes(load_values(system, None, override))  # schema, then model assembly
    for fragment in fragments:
        assert fragment in str(err.value)


def test_overrides_parse_engineering_notation() -> None:
    assert parse_overrides(["mount_stiffness=1.7e6", "scenario=flat_6kmh"]) == {
        "mount_stiffness": 1.7e6,
        "scenario": "flat_6kmh",
    }
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_overrides(["mount_stiffness"])


def test_params_file_without_node_section_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("other_node:\n  ros__parameters:\n    a: 1\n")
    with pytest.raises(ConfigError, match="no parameters for node 'cab_seat_sim'"):
        load_params_file(f, "cab_seat_sim")
