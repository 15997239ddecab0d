"""``vib-twin bench [--quick] [--json FILE] [--only GROUP ...]``: every figure of issue 6
beside its baseline, the limit this machine sets, measured in the same run (issue 13).

Each group of figures runs in turn (the offline ones in this process, the others as child
processes in a private ROS domain, killed at the end whatever happens); a group that fails
reports its figures as NaN, not met, with the error, and the run goes on. The offline,
simulate-to-bag, analysis and sweep figures are timed in this process (no interpreter start
in the figure); the live ones time child processes over DDS.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vib_twin.bench import bagfigs, calibration, live, offline, sweeps
from vib_twin.bench.figures import Check, Figure, failed
from vib_twin.bench.jitter import figure_specs as live_jitter_specs
from vib_twin.bench.jitter import jitter_figures
from vib_twin.bench.machine import machine_info
from vib_twin.bench.sizes import Sizes, sizes_for
from vib_twin.errors import VibTwinError

GroupRun = Callable[[Sizes, Path], list[Figure]]


@dataclass(frozen=True)
class Group:
    """Figures measured together; the specs name them if the measurement fails."""

    title: str
    run: GroupRun
    specs: tuple[tuple[str, str, float, Check], ...]


def _one(run: Callable[[Sizes, Path], Figure]) -> GroupRun:
    return lambda sizes, work: [run(sizes, work)]


def _offline(run: Callable[[Sizes], list[Figure]]) -> GroupRun:
    return lambda sizes, work: run(sizes)


SPEED = "sim s / wall s"
GROUPS: tuple[Group, ...] = (
    Group(
        "cab_seat offline",
        _offline(offline.cab_seat_figures),
        (
            ("cab_seat_offline_speed", SPEED, 20_000.0, Check.VALUE_AT_LEAST),
            ("cab_seat_vs_solve_ivp", SPEED, 10.0, Check.RATIO_AT_LEAST),
        ),
    ),
    Group(
        "isolation_table offline",
        _offline(offline.isolation_table_figures),
        (
            ("isolation_table_offline_speed", SPEED, 500.0, Check.VALUE_AT_LEAST),
            ("isolation_table_vs_solve_ivp", SPEED, 10.0, Check.RATIO_AT_LEAST),
        ),
    ),
    Group(
        "reflexion_joint offline",
        _offline(offline.reflexion_figures),
        (
            ("reflexion_yaw_test_offline_speed", SPEED, 2.0, Check.VALUE_AT_LEAST),
            ("reflexion_yaw_test_vs_solve_ivp", SPEED, 10.0, Check.RATIO_AT_LEAST),
            ("reflexion_free_response_offline_speed", SPEED, 5.0, Check.VALUE_AT_LEAST),
            ("reflexion_free_response_vs_solve_ivp", SPEED, 10.0, Check.RATIO_AT_LEAST),
        ),
    ),
    Group(
        "simulate to bag",
        _one(bagfigs.simulate_figure),
        (("simulate_to_bag_cab_seat", SPEED, 200.0, Check.VALUE_AT_LEAST),),
    ),
    Group(
        "recorder",
        _one(live.recorder_figure),
        (("recorder_vs_bare_take_loop", "msg/s", 0.8, Check.RATIO_AT_LEAST),),
    ),
    Group(
        "lockstep",
        _one(live.lockstep_figure),
        (("lockstep_vs_pingpong", "steps/s", 0.8, Check.RATIO_AT_LEAST),),
    ),
    Group(
        "analyze",
        bagfigs.analyze_figures,
        (
            ("analyze_vs_sequential_read", "MB/s", 0.5, Check.RATIO_AT_LEAST),
            ("analyze_peak_memory_mb", "MB", 300.0, Check.VALUE_BELOW),
        ),
    ),
    Group(
        "sweep",
        _offline(lambda sizes: [sweeps.sweep_figure(sizes)]),
        (("sweep_process_pool_speedup", "x", 0.8, Check.RATIO_AT_LEAST),),
    ),
    Group(
        "calibration",  # calibrate and identify (issue 16): calibration.py
        calibration.calibration_figures,
        (
            ("calibrate_interval_coverage_percent", "%", 90.0, Check.VALUE_BETWEEN),
            ("calibrate_vs_solve_ivp_fit", "record s / wall s", 20.0, Check.RATIO_AT_LEAST),
            ("calibrate_cab_30s_wall_s", "s", 30.0, Check.VALUE_BELOW),
            ("identify_long_bag_peak_memory_mb", "MB", 1.2, Check.RATIO_AT_MOST),
        ),
    ),
    Group(
        "live jitter",  # every 1 kHz sim node, 60 s (quick 10 s), recorded: jitter.py
        jitter_figures,
        live_jitter_specs(),
    ),
)
FIGURE_NAMES = tuple(spec[0] for group in GROUPS for spec in group.specs)


def group_key(group: Group) -> str:
    """The name ``--only`` takes: the title with underscores."""
    return group.title.replace(" ", "_")


GROUP_KEYS = tuple(group_key(g) for g in GROUPS)


def run_groups(
    sizes: Sizes, work: Path, log: Callable[[str], None], only: list[str] | None = None
) -> list[Figure]:
    figures: list[Figure] = []
    for index, group in enumerate(GROUPS):
        if only and group_key(group) not in only:
            continue
        folder = work / f"{index}_{group_key(group)}"
        folder.mkdir()
        started = time.perf_counter()
        try:
            got = group.run(sizes, folder)
        except Exception as exc:  # one broken measurement must not hide the others
            detail = f"{type(exc).__name__}: {exc}"
            log(f"bench: {group.title} FAILED: {detail}\n{traceback.format_exc()}")
            got = [failed(*spec[:3], spec[3], detail) for spec in group.specs]
        log(f"bench: {group.title}: {time.perf_counter() - started:.1f} s")
        figures += got
    return figures


def _number(x: float | None) -> str:
    if x is None:
        return "-"
    if not math.isfinite(x):
        return "nan"
    if x != 0 and (abs(x) >= 1e5 or abs(x) < 1e-2):
        return f"{x:.3g}"
    return f"{x:,.2f}" if abs(x) < 100 else f"{x:,.0f}"


def _target(f: Figure) -> str:
    if f.check == Check.VALUE_BETWEEN.value:
        return f"in [{_number(f.target)}, {_number(f.upper)}]"
    if f.check == Check.WITHIN_TWICE_FLOOR.value:
        return f"<= 2 x floor + {_number(f.target)}"
    return f"{f.check.replace('value', '').replace('ratio', 'ratio ')} {_number(f.target)}"


def table(figures: list[Figure]) -> str:
    rows = [("figure", "value", "unit", "baseline", "ratio", "target", "met")]
    for f in figures:
        rows.append(
            (
                f.name,
                _number(f.value),
                f.unit,
                _number(f.baseline),
                _number(f.ratio),
                _target(f),
                "yes" if f.met else "NO",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = [f"  {f.name}: {f.note}" for f in figures if f.note]
    return "\n".join([*lines, "", "notes:", *notes])


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def report(quick: bool, sizes: Sizes, figures: list[Figure]) -> dict[str, Any]:
    return {
        "machine": machine_info(),
        "quick": quick,
        "sizes": sizes.level.value,
        "figures": [_clean(f.as_dict()) for f in figures],
    }


def cmd_bench(args: argparse.Namespace) -> int:
    if args.durability:
        return cmd_durability(args)
    if (args.hours, args.split, args.bag) != (None, None, None):
        raise VibTwinError("--hours, --split and --bag apply to --durability only")
    for key in args.only or []:
        if key not in GROUP_KEYS:
            raise VibTwinError(f"--only {key!r}: not a group; valid: {', '.join(GROUP_KEYS)}")
    sizes = sizes_for(args.quick, args.tiny, args.analyze_seconds)

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="vib_twin_bench_") as tmp:
        figures = run_groups(sizes, Path(tmp), log, args.only)
    doc = report(bool(args.quick or args.tiny), sizes, figures)
    text = json.dumps(doc, indent=2, allow_nan=False)
    if args.json is not None:
        args.json.write_text(text + "\n")
    print(table(figures))
    print(f"\n{sizes.level.value} run, {time.perf_counter() - started:.0f} s")
    return 0


def cmd_durability(args: argparse.Namespace) -> int:
    """``--durability``: only the long yaw run of vib_twin/bench/durability.py (issue 7)."""
    from vib_twin.bench.durability import durability_run

    started = time.perf_counter()
    figures = durability_run(args.hours, args.split, args.bag)
    doc = {
        "machine": machine_info(),
        "quick": False,
        "sizes": "durability",
        "figures": [_clean(f.as_dict()) for f in figures],
    }
    if args.json is not None:
        args.json.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    print(table(figures))
    print(f"\ndurability run, {time.perf_counter() - started:.0f} s")
    return 0
