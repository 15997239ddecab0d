"""Compile the twins' numba kernels once after an install, into numba's on-disk cache.

Each kernel is compiled on its first call and cached beside its module; without this the
first node or test to step a twin pays the compile (10-30 s on 2 cores) inside its own
start-up. A short offline run of every scenario of every twin calls each kernel with the
argument types the nodes use. Run by scripts/setup.sh; quick when the cache is current.

    python scripts/warm_kernels.py
"""

from __future__ import annotations

import time

from vib_twin.systems import SYSTEMS, get_system, load_values

SHORT_S = 0.02  # simulated seconds per scenario: enough to step every kernel once


def main() -> None:
    start = time.perf_counter()
    for name in SYSTEMS:
        system = get_system(name.value)
        for scenario in system.scenario_names(load_values(system, None, {})):
            values = load_values(system, None, {"scenario": scenario, "duration": SHORT_S})
            for _ in system.run(values).segments:
                pass
    print(f"warm_kernels: numba kernels ready ({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
