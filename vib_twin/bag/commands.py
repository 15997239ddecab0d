"""``vib-twin bag info|reindex`` and ``vib-twin export``: argparse wiring.

``vib_twin/cli.py`` calls :func:`add_bag_commands` with its subparsers.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path


def cmd_bag_info(args: argparse.Namespace) -> int:
    from vib_twin.bag.info import bag_info, format_info

    info = bag_info(args.bag, check=args.check)
    print(json.dumps(asdict(info), indent=2) if args.json else format_info(info))
    return 0


def cmd_bag_reindex(args: argparse.Namespace) -> int:
    from vib_twin.bag.reindex import reindex
    from vib_twin.output_path import check_directory

    if args.bag.exists():  # it writes into the bag: refused before reading it if it cannot
        check_directory(args.bag if args.bag.is_dir() else args.bag.parent, "bag")
    report = reindex(args.bag)
    for f in report.files:
        kept = f"; damaged original kept as {f.damaged_copy.name}" if f.damaged_copy else ""
        if f.recovered:
            state = f"recovered {f.messages} messages ({f.end_reason}){kept}"
        elif f.set_aside and f.damaged_copy is not None:
            state = (
                f"holds no complete message ({f.end_reason}); set aside as "
                f"{f.damaged_copy.name}, not listed"
            )
        else:
            state = f"intact, {f.messages} messages"
        print(f"{f.path.name}: {state}", file=sys.stderr)
    if report.backup is not None:
        print(f"previous metadata.yaml kept as {report.backup.name}", file=sys.stderr)
    total = sum(f.messages for f in report.files)
    if report.metadata_path is not None:
        print(f"wrote {report.metadata_path} ({total} messages)")
    elif report.files[0].recovered:
        print(f"wrote {report.bag} ({total} messages)")
    else:
        print(f"{report.bag} is intact ({total} messages); nothing written")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from vib_twin.bag.export import Format, export

    written = export(args.bag, Format(args.format), args.out, args.topics, overwrite=args.force)
    for topic, path in written.items():
        print(f"{topic} -> {path}")
    return 0


def add_bag_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``bag`` (``info``, ``reindex``) and ``export`` on the vib-twin parser."""
    bag = sub.add_parser("bag", help="bag tools: info, reindex")
    bag_sub = bag.add_subparsers(dest="bag_command", required=True)

    p = bag_sub.add_parser("info", help="topics, types, counts, rates, duration, size")
    p.add_argument("bag", type=Path)
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--check",
        action="store_true",
        help="also print how many MCAP chunks were read and how many have a CRC (every chunk "
        "is checked whenever a bag is opened: a damaged one exits 2, named)",
    )
    p.set_defaults(func=cmd_bag_info)

    p = bag_sub.add_parser(
        "reindex",
        help="rebuild metadata.yaml; recover the messages of MCAP files cut short (SIGKILL)",
    )
    p.add_argument(
        "bag",
        type=Path,
        help="a bag directory (MCAP or sqlite3), or one .mcap file alone (recovered in place)",
    )
    p.set_defaults(func=cmd_bag_reindex)

    p = sub.add_parser("export", help="one CSV or Parquet table per topic, fields flattened")
    p.add_argument("bag", type=Path)
    p.add_argument("--format", choices=["csv", "parquet"], default="csv")
    p.add_argument("--out", type=Path, required=True, help="directory for the tables")
    p.add_argument("--topics", nargs="+", help="only these topics (default: all)")
    p.add_argument("--force", action="store_true", help="overwrite tables that exist already")
    p.set_defaults(func=cmd_export)
