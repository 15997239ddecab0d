"""The ``report`` and ``compare`` subcommands, for ``vib_twin.cli.build_parser`` to add."""

from __future__ import annotations

import argparse
from pathlib import Path

from vib_twin.system_names import SystemName

FIELD_BAG_HELP = "the twin of a field bag (one without /vib_twin/config)"


def cmd_report(args: argparse.Namespace) -> int:
    from vib_twin.analysis.report import report

    result = report(args.bags, args.out, args.system)
    for path in result.pages:
        if path != result.main:
            print(f"wrote {path}")
    print(f"report: {result.main}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from vib_twin.analysis.report import compare

    result = compare(args.bag_a, args.bag_b, args.out, args.system)
    print(f"comparison: {result.main}")
    return 0


def add_report_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``report BAG [BAG ...] --out DIR`` and ``compare BAG_A BAG_B --out DIR``."""
    p = sub.add_parser("report", help="HTML report of runs: plots, modes, headline numbers")
    p.add_argument("bags", type=Path, nargs="+", metavar="BAG")
    p.add_argument("--out", type=Path, required=True, help="directory for the pages and PNGs")
    p.add_argument("--system", choices=[s.value for s in SystemName], help=FIELD_BAG_HELP)
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("compare", help="two runs of one twin side by side: overlays, deltas")
    p.add_argument("bag_a", type=Path, metavar="BAG_A")
    p.add_argument("bag_b", type=Path, metavar="BAG_B")
    p.add_argument("--out", type=Path, required=True, help="directory for compare.html")
    p.add_argument("--system", choices=[s.value for s in SystemName], help=FIELD_BAG_HELP)
    p.set_defaults(func=cmd_compare)
