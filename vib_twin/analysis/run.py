"""What every twin's analysis shares: the result's opening and a record's time axis."""

from __future__ import annotations

from typing import Any

import numpy as np

from vib_twin.analysis.errors import AnalysisError
from vib_twin.bag.reader import Bag
from vib_twin.models.linear import FloatArray
from vib_twin.ros_interface import CONFIG_TOPIC


def twin_of(bag: Bag, system: str | None) -> str:
    """The twin that made ``bag``: the one its /vib_twin/config records, else ``system``
    (``--system``: a field bag records no config). One line when neither names a twin or
    the two disagree."""
    recorded = (bag.config or {}).get("system")
    if recorded is not None and system is not None and str(recorded) != system:
        raise AnalysisError(
            f"--system {system}: bag {bag.path} records a {recorded} run on {CONFIG_TOPIC}; "
            "give --system only for a bag without it, or name that twin"
        )
    if recorded is None and system is None:
        raise AnalysisError(
            f"bag {bag.path} has no {CONFIG_TOPIC} topic; cannot tell which twin made it: "
            "name it with --system"
        )
    return str(recorded if recorded is not None else system)


def run_header(bag: Bag, *keys: str) -> dict[str, Any]:
    """The bag and its recorded system, scenario and ``keys`` ("unknown" when not recorded:
    a field bag)."""
    config = bag.config or {}
    return {"bag": str(bag.path)} | {
        k: config.get(k, "unknown") for k in ("system", "scenario", *keys)
    }


def title(result: dict[str, Any]) -> str:
    """The first line of a summary: bag, system and scenario."""
    return f"{result['bag']}: {result['system']} / {result['scenario']}"


def seconds(stamp_ns: Any, t0_ns: int | None = None) -> FloatArray:
    """Stamps (ns) as seconds since ``t0_ns`` (default: the first stamp)."""
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    origin = stamps[0] if t0_ns is None else t0_ns
    return np.asarray((stamps - origin) * 1e-9, dtype=np.float64)


def median_rate(t: FloatArray) -> float:
    """Sampling rate (Hz) of times ``t`` (s) from their median step."""
    return 1.0 / float(np.median(np.diff(t)))
