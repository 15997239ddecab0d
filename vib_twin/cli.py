"""The ``vib-twin`` command: modes, offline simulation to a bag, analysis, design sweeps."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

# The parser is built on every call: nothing of the models, ROS or the numerics is imported
# here, each verb imports what it needs (`vib-twin --help` loads none of it; test_imports.py);
# nor YAML: until main() takes the signals, Ctrl-C gets Python's traceback.
from vib_twin.errors import VibTwinError
from vib_twin.stopping import Stop, Stopped, installed
from vib_twin.system_names import SystemName

if TYPE_CHECKING:
    from vib_twin.models.modes import Mode
    from vib_twin.systems import TwinSystem
    from vib_twin.systems.base import ReferenceMode

SYSTEM_NAMES = [s.value for s in SystemName]
# S-N exponents of engineering materials and joints: welded steel ~3, steel 4-5, composites
# ~10-20 (beyond, a load range's m-th power overflows)
BASQUIN_EXPONENTS = (1.0, 30.0)
MOMENT_ANGLES = 10_001  # most angles of a restoring-moment table


def as_json(doc: Any) -> str:
    """JSON with non-finite numbers (a run that never settles: inf) as null, so any
    JSON reader takes it."""

    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    return json.dumps(clean(doc), indent=2, allow_nan=False)


def _values(
    system: TwinSystem, args: argparse.Namespace, options: dict[str, tuple[str, Any]]
) -> Any:
    """--config, --set, then ``options`` (option -> (key, value); None: not given), each
    refused under the option the user typed."""
    from vib_twin.config import parse_overrides
    from vib_twin.systems import load_values

    overrides = parse_overrides(args.set or [])
    given = {option: kv for option, kv in options.items() if kv[1] is not None}
    return load_values(system, args.config, overrides, given)


def compare_with_reference(
    modes: list[Mode], reference: list[ReferenceMode]
) -> list[dict[str, Any]]:
    """Each paper mode against the oscillatory model mode paired with it
    (:func:`pair_with_reference`); ``model_mode`` is that mode's 1-based number or None."""
    from vib_twin.systems.base import pair_with_reference

    rows = []
    for ref, index in zip(reference, pair_with_reference(modes, reference), strict=True):
        model_hz = None if index is None else modes[index].frequency_hz
        rows.append(
            {
                "mode": ref.label,
                "dominant": ref.dominant,
                "paper_hz": ref.frequency_hz,
                "model_mode": None if index is None else index + 1,
                "model_hz": model_hz,
                "error_percent": None
                if model_hz is None
                else 100.0 * (model_hz - ref.frequency_hz) / ref.frequency_hz,
                "source": ref.source,
            }
        )
    return rows


def mode_json(mode: Mode) -> dict[str, Any]:
    """One entry of ``modes --json``: the same keys for every kind, None where it has none."""
    return {
        "kind": mode.kind.value,
        "frequency_hz": mode.frequency_hz,
        "damped_frequency_hz": mode.damped_frequency_hz,
        "damping_ratio": mode.damping_ratio,
        "time_constant_s": mode.time_constant_s,
        "dominant": mode.dominant,
        "shape": mode.shape,
    }


def _duration(seconds: float) -> str:
    """Three significant digits; hours from an hour on (the JSON has the seconds)."""
    return f"{seconds:#.3g} s" if seconds < 3600 else f"{seconds / 3600:#.3g} h"


def _zeta(value: float) -> str:
    # a ratio that rounds to 0.000 but is not zero (a near-undamped mode) keeps its sign
    return f"{value:6.3f}" if value == 0 or abs(value) >= 5e-4 else f"{value:.1e}"


def mode_text(mode: Mode) -> str:
    """A mode in words: a pair by its frequencies, a real eigenvalue by its time constant."""
    from vib_twin.models.modes import ModeKind

    tail = f"  dominant {mode.dominant}"
    tau = mode.time_constant_s
    hz, damped_hz, zeta = mode.frequency_hz, mode.damped_frequency_hz, mode.damping_ratio
    if hz is not None and damped_hz is not None and zeta is not None:  # a pair
        line = f"{hz:8.3f} Hz  damped {damped_hz:8.3f} Hz  zeta {_zeta(zeta)}{tail}"
        if mode.kind is ModeKind.DIVERGENT and tau is not None:
            line += f"  divergent (flutter), grows e-fold in {_duration(tau)}"
        return line
    if mode.kind is ModeKind.OVERDAMPED and tau is not None:
        return f"overdamped (real eigenvalue), time constant {_duration(tau)}{tail}"
    if mode.kind is ModeKind.DIVERGENT and tau is not None:
        return f"divergent (statically unstable), grows e-fold in {_duration(tau)}{tail}"
    return f"neutral (zero eigenvalue: no restoring force){tail}"


def cmd_modes(args: argparse.Namespace) -> int:
    from vib_twin.systems import get_system

    system = get_system(args.system)
    values = _values(system, args, {})
    modes = system.modes(values)
    comparison = compare_with_reference(modes, system.reference_modes())
    if args.json:
        doc = {
            "system": system.name.value,
            "modes": [mode_json(m) for m in modes],
            "reference": comparison,
        }
        print(as_json(doc))
        return 0
    print(f"{system.name.value}: natural frequencies (undamped), damped, damping ratio")
    for i, m in enumerate(modes, start=1):
        print(f"  mode {i}: {mode_text(m)}")
    if comparison:
        width = max(16, *(len(row["mode"]) for row in comparison))
        print("against the paper (oscillatory modes only):")
        print(f"  {'mode':{width}s} {'paper Hz':>9s} {'model Hz':>9s} {'error':>8s}")
        for row in comparison:
            head = f"  {row['mode']:{width}s} {row['paper_hz']:9.2f}"
            if row["model_hz"] is None:
                print(f"{head} {'-':>9s}  {_unpaired(modes, row['dominant'])}")
            else:
                print(f"{head} {row['model_hz']:9.2f} {row['error_percent']:+7.1f}%")
        print(f"  ({comparison[0]['source']})")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from vib_twin.calibration.command import calibrate, calibrate_bags
    from vib_twin.systems import get_system

    system = get_system(args.system)
    values = _values(system, args, {})
    if args.bag:
        doc, text = calibrate_bags(
            system, values, args.bag, args.param, args.out, args.bootstrap,
            args.backend, args.jobs, args.scheduler, args.validate or (), args.report,
        )  # fmt: skip
    else:
        doc, text = calibrate(
            system, values, args.modes, args.param, args.out, args.validate or (), args.report
        )
    print(as_json(doc) if args.json else text)
    return 0


def _unpaired(modes: list[Mode], dominant: str) -> str:
    """Why a paper mode has no model mode: what the model's modes of that DOF are."""
    same = [
        f"mode {i} is {m.kind.value}"
        + ("" if m.frequency_hz is None else f" at {m.frequency_hz:.2f} Hz")
        for i, m in enumerate(modes, 1)
        if m.dominant == dominant
    ]
    return f"no oscillatory mode dominated by {dominant}" + (
        f" ({', '.join(same)})" if same else ""
    )


def cmd_simulate(args: argparse.Namespace) -> int:
    from vib_twin.bag.metadata import qos_profile
    from vib_twin.bag.run_writer import write_run
    from vib_twin.bag.writer import Storage, check_output
    from vib_twin.systems import get_system

    system = get_system(args.system)
    split_ns = _split_ns(args.max_duration)
    check_output(args.out, args.force)  # before the simulation: a refusal costs nothing
    excitation = None if args.excitation_file is None else str(args.excitation_file)
    options = {
        "--scenario": ("scenario", args.scenario),
        "--excitation-file": ("excitation_file", excitation),
        "--duration": ("duration", args.duration),
        "--noise-seed": ("noise_seed", args.noise_seed),
    }
    values = _values(system, args, options)
    topics = system.topics()
    types = {spec.name: spec.msgtype for spec in topics}
    wanted = set(args.topics) if args.topics else set(types)
    unknown = wanted - set(types)
    if unknown:
        raise VibTwinError(
            f"--topics {sorted(unknown)}: not published by {system.name.value}; "
            f"valid: {sorted(types)}"
        )
    qos = {spec.name: [qos_profile(spec.qos)] for spec in topics}
    count = write_run(
        args.out,
        system.run(values),
        types,
        wanted,
        Storage(args.storage),
        args.compress,
        split_ns,
        overwrite=args.force,
        qos=qos,
    )
    print(f"wrote {args.out} ({count} messages)")
    return 0


def _split_ns(max_duration: float | None) -> int | None:
    """``--max-duration`` in whole nanoseconds of bag time (None: one file), refused below
    the shortest split (:data:`vib_twin.bag.writer.MIN_SPLIT_S`)."""
    from vib_twin.bag.writer import split_duration_ns

    return split_duration_ns("--max-duration", max_duration)


def cmd_analyze(args: argparse.Namespace) -> int:
    from vib_twin.analysis.run import twin_of
    from vib_twin.bag.reader import Bag
    from vib_twin.systems import get_system

    m = args.basquin_exponent
    low, high = BASQUIN_EXPONENTS
    if m is not None and not low <= m <= high:  # before the bag is read: NaN fails here too
        raise VibTwinError(
            f"--basquin-exponent {m!r} is invalid; valid: a number >= {low:g} and <= {high:g} "
            "(welded steel ~3, steel 4-5, composites ~10)"
        )
    with Bag(args.bag) as bag:
        system = get_system(twin_of(bag, args.system))
        options = {} if m is None else {"basquin_exponent": m}
        result = system.analyze(bag, **options)
    if bag.cut_short:  # the numbers are of what was recorded: say so, on stderr and in JSON
        result["cut_short"] = bag.cut_short
        print(f"vib-twin: bag {args.bag} was cut short: {bag.cut_short}", file=sys.stderr)
    if args.json:
        print(as_json(result))
    else:
        print(system.summary(result))
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from vib_twin.analysis.identify_bag import (
        EXCITATIONS,
        default_band,
        identify_channels,
        imu_topics,
        read_channels,
        summary,
    )
    from vib_twin.analysis.identify_stream import identify_streamed
    from vib_twin.analysis.run import twin_of
    from vib_twin.bag.reader import Bag
    from vib_twin.systems import get_system, load_values

    if (args.window is None) != (args.step is None):
        raise VibTwinError("--window S and --step S go together; give both or neither")
    if args.band is not None and not 0 < args.band[0] < args.band[1]:
        raise VibTwinError(
            f"--band {args.band[0]:g} {args.band[1]:g} is invalid; valid: 0 < FMIN < FMAX"
        )
    with Bag(args.bag) as bag:
        name = twin_of(bag, args.system)
        system = get_system(name)
        band = args.band
        if band is None:
            hz = [
                m.frequency_hz
                for m in system.modes(load_values(system, None, {}))
                if m.frequency_hz
            ]
            band = default_band(hz)
        topics = imu_topics(bag, args.topics)
        excitation = EXCITATIONS.get(name)
        if args.window is None:  # the whole record, streamed: the memory of a block
            result: Any = identify_streamed(bag, topics, tuple(band), excitation)
        else:
            channels = read_channels(bag, topics, tuple(band), excitation, decimated=False)
            result = identify_channels(channels, tuple(band), (args.window, args.step))
    results = result if isinstance(result, list) else [result]
    if args.json:
        docs = [r.as_dict() for r in results]
        print(as_json(docs if isinstance(result, list) else docs[0]))
    else:
        print("\n\n".join(summary(r) for r in results))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from vib_twin.systems import get_system

    system = get_system(args.system)
    values = _values(system, args, {"--scenario": ("scenario", args.scenario)})
    from vib_twin.sweep import run_sweep

    points = run_sweep(
        system.name.value, values, args.param, args.values, args.backend, args.jobs, args.scheduler
    )
    best = min(points, key=lambda p: p.metrics["objective"])
    if args.json:
        doc = {
            "system": system.name.value,
            "scenario": values.get("scenario"),
            "parameter": args.param,
            "points": [{"value": p.value, **p.metrics} for p in points],
            "best": {"value": best.value, **best.metrics},
        }
        print(as_json(doc))
        return 0
    keys = list(points[0].metrics)
    print(f"{system.name.value} sweep of {args.param} ({values.get('scenario')}):")
    print("  " + f"{args.param:>16s} " + " ".join(f"{k:>22s}" for k in keys))
    for p in points:
        mark = "  <- min objective" if p is best else ""
        print("  " + f"{p.value:16.6g} " + " ".join(f"{p.metrics[k]:22.6g}" for k in keys) + mark)
    return 0


def cmd_restoring_moment(args: argparse.Namespace) -> int:
    """Seed 002 Figs. 5-6: pressure restoring moments of the joint over yaw and pitch."""
    import numpy as np

    from vib_twin.models.reflexion_joint import ReflexionJointModel, restoring_moments
    from vib_twin.output_path import check_file

    if args.plot is not None:  # before the model: a refusal costs nothing
        check_file(args.plot, "--plot")
    top, step = args.max_deg, args.step_deg
    if not 0 < top <= 180:
        raise VibTwinError(f"--max-deg {top!r} is invalid; valid: a number > 0 and <= 180 deg")
    finest = 2 * top / (MOMENT_ANGLES - 1)  # each angle is a call into the model
    if not finest <= step <= top:
        raise VibTwinError(
            f"--step-deg {step!r} is invalid for --max-deg {top:g}; valid: a number >= "
            f"{finest:g} (at most {MOMENT_ANGLES} angles) and <= {top:g} deg"
        )
    degrees = np.arange(-top, top + 0.5 * step, step)
    yaw, pitch = restoring_moments(ReflexionJointModel(), np.radians(degrees))
    if args.plot is not None:
        from vib_twin.analysis.plots import restoring_moment_figure

        restoring_moment_figure(degrees, yaw, pitch, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.json:
        doc = {"angle_deg": degrees, "yaw_moment_nm": yaw, "pitch_moment_nm": pitch}
        print(as_json({k: v.tolist() for k, v in doc.items()}))
        return 0
    print("reflexion joint, Table 2 pressures: restoring moments (N m)")
    print(f"  {'angle (deg)':>11s} {'yaw moment':>12s} {'pitch moment':>13s}")
    for a, my, mp in zip(degrees, yaw, pitch, strict=True):
        print(f"  {a:11.2f} {my:12.1f} {mp:13.1f}")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    """A twin's parameters and what its input files may hold: name, default, unit, physical
    bounds (what --set, --config, the nodes' -p and the file readers refuse beyond them)."""
    from vib_twin.nodes.node_help import parameter_lines
    from vib_twin.systems import get_system

    system = get_system(args.system)
    parts = {"parameters": system.schema, **system.file_schemas}
    if args.json:
        keys = ("name", "default", "unit", "minimum", "maximum", "zero_means", "description")
        doc: dict[str, list[dict[str, Any]]] = {}
        for part, schema in parts.items():
            specs = schema.specs.values()
            doc[part] = [
                {k: getattr(s, k) for k in keys} | {"valid": s.valid_range()} for s in specs
            ]
        print(as_json(doc))
        return 0
    how = "set with --set NAME=VALUE or a --config params file"
    for part, schema in parts.items():
        print(f"{args.system}: {part} (NAME = DEFAULT UNIT, then the valid values; {how}):")
        print("\n".join(line for s in schema.specs.values() for line in parameter_lines(s)))
        how = "in the file"
    return 0


def _path(text: str) -> Path:
    """A path option's value: '' is refused (as a Path it would be the current directory)."""
    if not text:
        raise argparse.ArgumentTypeError("an empty path; give a file")
    return Path(text)


class _Parser(argparse.ArgumentParser):
    """A bad command line in one line naming the argument (its verbs' parsers too)."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vib-twin", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("system", choices=SYSTEM_NAMES)
        p.add_argument("--config", type=_path, help="ROS 2 params file overriding the defaults")
        keys = "override a key (vib-twin params SYSTEM lists the keys and their valid ranges)"
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help=keys)

    p = sub.add_parser("modes", help="natural frequencies, damping ratios, mode shapes")
    common(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("calibrate", help="fit schema parameters to measured modes or bags")
    common(p)
    data = p.add_mutually_exclusive_group(required=True)
    data.add_argument("--modes", type=_path, help="identify --json output or YAML")
    data.add_argument(
        "--bag", type=_path, action="append", help="a measured record (inputs and outputs)"
    )
    p.add_argument(
        "--param",
        action="append",
        required=True,
        help="NAME, or 'NAME[i,j]' for elements of a vector (one factor per --param)",
    )
    p.add_argument("--out", type=_path, help="params file of the calibrated parameter set")
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--bootstrap", type=int, default=1000, metavar="N", help="--bag: block-bootstrap replicates"
    )
    p.add_argument("--backend", choices=["process", "dask", "serial"], default="serial")
    p.add_argument("--jobs", type=int, help="workers of --backend process|dask (default: cores)")
    p.add_argument("--scheduler", help="dask: scheduler address, e.g. tcp://host:8786")
    p.add_argument(
        "--validate",
        type=_path,
        nargs="+",
        metavar="BAG",
        help="held-out bags: per-output NRMSE, identified modes, pass/fail before and after",
    )
    p.add_argument(
        "--report",
        type=_path,
        metavar="DIR",
        help="--validate: a page of each held-out bag's outputs against the twin before/after",
    )
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("simulate", help="run a scenario offline straight into a bag")
    common(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--scenario", help="a scenario of the twin's scenarios file")
    source.add_argument(
        "--excitation-file", type=_path, help="cab_seat: CSV of the mount base motion"
    )
    p.add_argument("--out", type=Path, required=True, help="bag directory to create")
    p.add_argument(
        "--duration",
        type=float,
        help="s of simulated time; 0 (the default) runs the whole scenario; at least 2 samples",
    )
    p.add_argument(
        "--noise-seed",
        type=int,
        metavar="N",
        help="add white sensor noise of the stated variances, reproducible from N >= 0",
    )
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    p.add_argument("--compress", action="store_true", help="zstd-compress the storage")
    p.add_argument("--topics", nargs="+", help="record only these topics")
    p.add_argument(
        "--max-duration",
        type=float,
        metavar="S",
        help="split the bag every S >= 1 s of bag time (BAG_0.mcap, BAG_1.mcap, ...)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing bag at --out (only a bag directory is ever replaced)",
    )
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("analyze", help="spectra, total power and ISO 2631-1 of a bag")
    p.add_argument("bag", type=Path)
    p.add_argument("--system", choices=SYSTEM_NAMES, help="the twin (a bag without config)")
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--basquin-exponent",
        type=float,
        help="reflexion_joint yaw-test bags: S-N exponent m of the damage-equivalent loads, "
        "1 to 30 (default 4)",
    )
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("identify", help="modes, damping and shapes identified from a bag")
    p.add_argument("bag", type=Path)
    p.add_argument("--topics", nargs="+", help="Imu topics (default: every one in the bag)")
    p.add_argument("--band", type=float, nargs=2, metavar=("FMIN", "FMAX"), help="Hz")
    p.add_argument("--window", type=float, metavar="S", help="identify per window of S s")
    p.add_argument("--step", type=float, metavar="S", help="windows every S s")
    p.add_argument("--system", choices=SYSTEM_NAMES, help="the twin (a bag without config)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("sweep", help="total power against a design parameter")
    common(p)
    p.add_argument("--param", required=True)
    p.add_argument("--values", type=float, nargs="+", required=True)
    p.add_argument(
        "--backend",
        choices=["process", "dask", "serial"],
        default="process",
        help="process pool on this machine (default), a Dask cluster, or one after the other",
    )
    p.add_argument("--jobs", type=int, help="workers (default: every core)")
    p.add_argument("--scheduler", help="dask: scheduler address, e.g. tcp://host:8786")
    p.add_argument("--scenario", help="a scenario of the twin's scenarios file")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("restoring-moment", help="pressure restoring moments of the pipe joint")
    p.add_argument("--max-deg", type=float, default=10.0, help="largest angle, <= 180 (deg)")
    p.add_argument("--step-deg", type=float, default=1.0, help="angle step (deg)")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw Figs. 5-6 to this file")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_restoring_moment)

    p = sub.add_parser("params", help="a twin's parameters: defaults, units, valid ranges")
    p.add_argument("system", choices=SYSTEM_NAMES)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_params)

    from vib_twin.analysis.report_commands import add_report_commands
    from vib_twin.bag.commands import add_bag_commands
    from vib_twin.bench.arguments import add_bench_command

    add_bag_commands(sub)
    add_report_commands(sub)
    add_bench_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    # first: from here on a signal ends in one line (vib_twin.stopping), even in the parser;
    # main() is the program (the console script), main(argv) a call from Python
    with installed(program=argv is None) as stop:
        try:
            status = _run(argv, stop)
        except Stopped as exc:  # one that came as _run began or ended (outside its try)
            status = _stopped(exc, exc)
    sys.exit(status)


def _run(argv: Sequence[str] | None, stop: Stop) -> int:
    """The command's exit status; every error and signal as one line on stderr."""
    from vib_twin.bag.errors import BagWriteError
    from vib_twin.output_path import OutputWriteError

    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except Stopped as exc:
        return _stopped(exc, exc)
    except (BagWriteError, OutputWriteError) as exc:  # a write fault: says what was left
        print(f"vib-twin: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `vib-twin modes cab_seat | head`: the reader has gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error at exit
        return 141  # 128 + SIGPIPE, as a shell reports it
    except (Exception, KeyboardInterrupt) as exc:
        signalled = stop.stopped()
        if signalled is not None:  # an error the signal caused (cut into a library call)
            return _stopped(signalled, exc)
        if isinstance(exc, KeyboardInterrupt):  # raised without our handler (a library's)
            return _stopped(Stopped(signal.SIGINT), exc)
        if not isinstance(exc, VibTwinError):
            raise
        print(f"vib-twin: error: {_notes(exc, str(exc))}", file=sys.stderr)
        return 2


def _stopped(stopped: Stopped, exc: BaseException) -> int:
    """``vib-twin: interrupted: NOTES`` (what the command left: a bag cut short, the outputs
    complete), exit 130 / 143."""
    what, _, name = stopped.why.partition(" ")
    print(f"vib-twin: {what}: {_notes(exc) or f'stopped {name}'}", file=sys.stderr)
    return stopped.status


def _notes(exc: BaseException, text: str = "") -> str:
    """``text`` and the notes on ``exc`` (a bag it cut short) on one line."""
    return "; ".join(part for part in (text, *getattr(exc, "__notes__", ())) if part)


if __name__ == "__main__":
    main()
