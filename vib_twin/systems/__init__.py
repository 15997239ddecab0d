"""The registry of twins: the CLI, the nodes and the tests look a system up here."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from vib_twin.config import ParameterValue, coerce, shown
from vib_twin.errors import ConfigError
from vib_twin.system_names import SystemName
from vib_twin.systems import base
from vib_twin.systems.base import TwinSystem, check_duration
from vib_twin.systems.cab_seat import CabSeatSystem
from vib_twin.systems.isolation_table import IsolationTableSystem
from vib_twin.systems.reflexion_joint import ReflexionJointSystem

SYSTEMS: dict[SystemName, type[TwinSystem]] = {
    SystemName.CAB_SEAT: CabSeatSystem,
    SystemName.ISOLATION_TABLE: IsolationTableSystem,
    SystemName.REFLEXION_JOINT: ReflexionJointSystem,
}

# A command-line option that stands for a parameter: option -> (key, value), e.g.
# {"--duration": ("duration", 2.0)}
Options = Mapping[str, tuple[str, Any]]


def get_system(name: str) -> TwinSystem:
    """The twin called ``name``; a clear error lists the valid names."""
    try:
        return SYSTEMS[SystemName(name)]()
    except ValueError:
        raise ConfigError(
            f"system {name!r} is unknown; valid: {', '.join(s.value for s in SYSTEMS)}"
        ) from None


def load_values(
    system: TwinSystem,
    config: Path | None,
    overrides: Mapping[str, Any],
    options: Options | None = None,
) -> dict[str, ParameterValue]:
    """Validated parameters (:func:`base.load_values`), then ``options`` over them: each
    refused under the option the user typed, not the key it sets."""
    values = base.load_values(system, config, overrides)
    given: dict[str, str] = {}  # key -> option
    for option, (key, raw) in (options or {}).items():
        spec = system.schema.specs.get(key)
        if spec is None:
            takers = [name.value for name, twin in SYSTEMS.items() if key in twin.schema.specs]
            raise ConfigError(
                f"{option} does not apply to {system.name.value}: only {', '.join(takers)} "
                f"take{'s' if len(takers) == 1 else ''} it"
            )
        try:
            values[key] = coerce(spec, raw, option)
        except ConfigError:
            raise ConfigError(
                f"{option} {shown(raw)} is invalid; valid: {spec.valid_range()}"
            ) from None
        given[key] = option
    if "scenario" in given:  # a name the twin has, not an error of its run later
        names = system.scenario_names(values)
        if values["scenario"] not in names:
            raise ConfigError(
                f"{given['scenario']} {shown(values['scenario'])} is not a scenario of "
                f"{system.name.value}; valid: {', '.join(names)}"
            )
    if "duration" in given:
        check_duration(system.name, values, system.shortest_run(values), given["duration"])
    return values


__all__ = ["SYSTEMS", "Options", "SystemName", "TwinSystem", "get_system", "load_values"]
