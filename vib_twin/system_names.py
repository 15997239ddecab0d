"""The twins' names, in a module of their own so that ``vib-twin``'s parser can list them
without importing a twin (the registry, :mod:`vib_twin.systems`, imports every model)."""

from __future__ import annotations

from enum import StrEnum


class SystemName(StrEnum):
    CAB_SEAT = "cab_seat"
    ISOLATION_TABLE = "isolation_table"
    REFLEXION_JOINT = "reflexion_joint"
