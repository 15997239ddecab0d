"""The registry of twins: the CLI, the nodes and the tests look a system up here."""

from __future__ import annotations

from vib_twin.errors import ConfigError
from vib_twin.system_names import SystemName
from vib_twin.systems.base import TwinSystem, load_values
from vib_twin.systems.cab_seat import CabSeatSystem
from vib_twin.systems.isolation_table import IsolationTableSystem
from vib_twin.systems.reflexion_joint import ReflexionJointSystem

SYSTEMS: dict[SystemName, type[TwinSystem]] = {
    SystemName.CAB_SEAT: CabSeatSystem,
    SystemName.ISOLATION_TABLE: IsolationTableSystem,
    SystemName.REFLEXION_JOINT: ReflexionJointSystem,
}


def get_system(name: str) -> TwinSystem:
    """The twin called ``name``; a clear error lists the valid names."""
    try:
        return SYSTEMS[SystemName(name)]()
    except ValueError:
        raise ConfigError(
            f"system {name!r} is unknown; valid: {', '.join(s.value for s in SYSTEMS)}"
        ) from None


__all__ = ["SYSTEMS", "SystemName", "TwinSystem", "get_system", "load_values"]
