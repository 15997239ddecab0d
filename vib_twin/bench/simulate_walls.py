"""``python -m vib_twin.bench.simulate_walls REPEATS WORK_DIR SIMULATE_ARG ...``: wall times of
``vib-twin simulate`` run in one process (the simulate-to-bag figure, ``bagfigs``).

A child of the benchmark, not a part of it: it imports ``vib_twin.cli``, whose ``bench`` verb
imports the benchmark, so calling the command in the benchmark's own process would make an
import cycle. The imports are paid once, in a short warm-up run; each timed run is parsing, the
model, the messages and the bag closed. Prints one JSON line: ``{"walls_s": [...], "bag_mb": x}``.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import sys
import time
from pathlib import Path

from vib_twin import cli


def simulate_in_process_s(argv: list[str]) -> float:
    """Wall time of one ``vib-twin simulate`` in this process: arguments parsed, model run,
    messages made, bag written and closed (imports and process start not included)."""
    parser = cli.build_parser()
    start = time.perf_counter()
    args = parser.parse_args(argv)
    with contextlib.redirect_stdout(io.StringIO()):
        status = args.func(args)
    wall = time.perf_counter() - start
    if status != 0:
        raise SystemExit(f"vib-twin {' '.join(argv)} returned status {status}")
    return wall


def main() -> None:
    repeats, work, argv = int(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
    simulate_in_process_s([*argv[:4], "--duration", "0.1", "--out", str(work / "warm_up")])
    walls = []
    size_mb = 0.0
    for i in range(repeats):
        out = work / f"simulated_{i}"
        walls.append(simulate_in_process_s([*argv, "--out", str(out)]))
        size_mb = sum(f.stat().st_size for f in out.iterdir()) / 1e6
        shutil.rmtree(out)  # ~20 MB each
    print(json.dumps({"walls_s": walls, "bag_mb": size_mb}))


if __name__ == "__main__":
    main()
