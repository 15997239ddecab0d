"""Whether a run simulated whole fits in memory, checked before it allocates (issue 15).

The cab, the table and the joint's free and forced runs hold their whole run in memory
(the yaw test streams: one segment whatever its duration, so its bound is the disk, which
the bag writer checks). Each twin counts what its run holds at its peak from the arrays its
code makes (:class:`HeldRun`: float64 values per sample, and what does not scale with the
samples); a run that needs more than this process can still take is refused in one line
saying what it needs, what there is and the longest run that would fit, before anything is
allocated or written. (Linux overcommits: an allocation too large often succeeds and the
kernel kills the process later, so the check cannot be left to numpy's MemoryError.)
"""

from __future__ import annotations

import os
import resource
from dataclasses import dataclass
from pathlib import Path

from vib_twin.errors import ConfigError

FLOAT = 8  # bytes of a float64
_UNITS = ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")


@dataclass(frozen=True)
class HeldRun:
    """What a run held whole needs: ``seconds`` simulated, at ``samples_per_s`` samples a
    second (``rate``: what sets them, for the message), each holding ``floats_per_sample``
    float64 values at the run's peak."""

    seconds: float
    samples_per_s: float
    floats_per_sample: float
    rate: str
    whole_scenario: bool = False  # duration 0: the scenario's own length
    held: str = ""  # what is held whole ('': the run, simulated whole)

    def bytes_for(self, seconds: float) -> float:
        return seconds * self.samples_per_s * self.floats_per_sample * FLOAT

    @property
    def bytes(self) -> float:
        return self.bytes_for(self.seconds)


def size_text(n_bytes: float) -> str:
    """``7.1 PiB``, ``21.3 GiB``: binary units, three significant digits at most."""
    value, unit = float(n_bytes), 0
    while value >= 1024 and unit < len(_UNITS) - 1:
        value, unit = value / 1024, unit + 1
    return f"{value:.0f} {_UNITS[unit]}" if unit == 0 else f"{value:.3g} {_UNITS[unit]}"


def available_memory() -> int:
    """Bytes this process can still allocate: the kernel's estimate of memory available
    without swapping (``MemAvailable``; else the free pages), less if an address-space
    limit (RLIMIT_AS, ``ulimit -v``) leaves less."""
    available = _meminfo_kib("MemAvailable")
    if available is not None:
        free = available * 1024
    else:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        used = (_meminfo_kib("VmSize", Path("/proc/self/status")) or 0) * 1024
        free = min(free, max(0, soft - used))
    return int(free)


def _meminfo_kib(key: str, path: Path = Path("/proc/meminfo")) -> int | None:
    """A ``KEY: N kB`` line of a /proc file, in KiB (None if there is none)."""
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        name, _, rest = line.partition(":")
        if name == key and rest.split():
            return int(rest.split()[0])
    return None


def check_fits(system: str, held: HeldRun | None, copies: int = 1) -> None:
    """Refuse (ConfigError) a run of ``system`` whose ``copies`` held at once (a sweep's
    points in parallel) need more memory than is available; None: it streams."""
    if held is None:
        return
    need = copies * held.bytes
    have = available_memory()
    if need <= have:
        return
    most = have / copies / held.bytes_for(1.0)
    whole = " (the whole scenario)" if held.whole_scenario else ""
    points = f" per point, {size_text(need)} for {copies} points at once" if copies > 1 else ""
    fewer = " or fewer --jobs" if copies > 1 else ""
    what = held.held or "the run is simulated whole"
    raise ConfigError(
        f"duration {held.seconds:g} s{whole} of {system} at {held.rate} needs about "
        f"{size_text(held.bytes)} of memory{points} ({what}); this "
        f"machine has {size_text(have)} available: give a shorter duration{fewer} (at most "
        f"about {most:.3g} s here)"
    )
