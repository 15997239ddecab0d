"""The options of ``vib-twin bench``, defined without importing the benchmark: ``vib-twin``
builds its parser on every call, and the figures' modules (numba, mcap, dask, rclpy) load only
when the verb runs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

# ``--only`` takes these: the groups' titles in vib_twin/bench/commands.py with underscores
# (test/test_bench.py checks that the two agree).
GROUP_KEYS = (
    "cab_seat_offline",
    "isolation_table_offline",
    "reflexion_joint_offline",
    "simulate_to_bag",
    "recorder",
    "lockstep",
    "analyze",
    "sweep",
    "calibration",
    "live_jitter",
)


def run_bench(args: argparse.Namespace) -> int:
    """The verb: the benchmark's modules are imported here, not when the parser is built."""
    from vib_twin.output_path import check_directory, check_file

    if args.json is not None:  # before minutes of figures: a refusal costs nothing
        check_file(args.json, "--json")
    if args.bag is not None:
        check_directory(args.bag, "--bag")
    from vib_twin.bench.commands import cmd_bench

    return cmd_bench(args)


def add_bench_command(sub: Any) -> None:
    """Register ``bench`` on the ``vib-twin`` subparsers."""
    p = sub.add_parser("bench", help="performance figures of issue 6, each beside a baseline")
    p.add_argument("--quick", action="store_true", help="smaller sizes (< 3 min on 2 cores)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the figures as JSON here")
    p.add_argument("--tiny", action="store_true", help="tiny sizes, for the tests (seconds)")
    p.add_argument(
        "--only",
        nargs="+",
        metavar="GROUP",
        help=f"run only these groups of figures ({', '.join(GROUP_KEYS)})",
    )
    p.add_argument(
        "--analyze-seconds",
        type=float,
        metavar="S",
        help="simulated seconds of the analysed cab bag (~1.2 MB per s: 1 GB ~ 830 s; "
        "default 120 full, 20 quick)",
    )
    p.add_argument(
        "--durability",
        action="store_true",
        help="only the long run: the yaw test streamed for --hours into a bag split every "
        "--split s (issue 7; not in the default or quick run; 1 h ~ 20 min on 2 cores)",
    )
    p.add_argument("--hours", type=float, metavar="H", help="--durability: simulated h (1)")
    p.add_argument("--split", type=float, metavar="S", help="--durability: s per bag file (60)")
    p.add_argument(
        "--bag", type=Path, metavar="DIR", help="--durability: keep the bag here (default: removed)"
    )
    p.set_defaults(func=run_bench)
