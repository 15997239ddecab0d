"""What every twin offers the CLI, the nodes and the tests."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np
import yaml

from vib_twin import __version__
from vib_twin.config import (
    ParameterKind,
    ParameterSpec,
    ParameterValue,
    Schema,
    as_float,
    config_dir,
    load_params_file,
    read_yaml,
)
from vib_twin.errors import ConfigError
from vib_twin.models.modes import Mode
from vib_twin.ros_interface import MessageColumns, TopicSpec, Values, rows
from vib_twin.runs import Run, Segment, TopicBatch
from vib_twin.sensor_noise import NO_NOISE, SEED_MAX
from vib_twin.system_names import SystemName

if TYPE_CHECKING:
    from vib_twin.analysis.report_model import ModeRow, TwinReport
    from vib_twin.bag.reader import Bag
    from vib_twin.resources import HeldRun

T = TypeVar("T")


@dataclass(frozen=True)
class ReferenceMode:
    """A natural frequency stated in the seed paper, to compare the model with."""

    label: str  # e.g. "cab roll"
    dominant: str  # DOF name the mode is dominated by
    frequency_hz: float
    source: str  # e.g. "seed 000 Table 2 (measured)"


def pair_with_reference(
    modes: Sequence[Mode], reference: Sequence[ReferenceMode]
) -> list[int | None]:
    """For each paper mode, the index of the model mode it is compared with: the first
    oscillatory mode dominated by the same DOF that no earlier paper mode took; None if none.

    Oscillatory only: a real eigenvalue has no frequency, and a divergent mode is no vibration
    about a stable state, whatever the paper measured there.
    """
    taken: set[int] = set()
    pairs: list[int | None] = []
    for ref in reference:
        index = next(
            (
                i
                for i, m in enumerate(modes)
                if m.oscillatory and m.dominant == ref.dominant and i not in taken
            ),
            None,
        )
        if index is not None:
            taken.add(index)
        pairs.append(index)
    return pairs


@dataclass(frozen=True)
class SweepPoint:
    value: float
    metrics: dict[str, float]


class TwinSystem(Protocol):
    """A digital twin: configuration schema, model, scenarios and its topics."""

    name: SystemName
    node_name: str
    params_file: str  # file name in config/
    # nodes whose params-file sections also configure an offline run (keys "<node>.<key>")
    companion_nodes: tuple[str, ...]
    schema: Schema
    # what the twin's input files may hold, with physical bounds, by part of a file
    file_schemas: Mapping[str, Schema]

    def scenario_names(self, values: Mapping[str, ParameterValue]) -> list[str]: ...

    def modes(self, values: Mapping[str, ParameterValue]) -> list[Mode]: ...

    def reference_modes(self) -> list[ReferenceMode]: ...

    def topics(self) -> list[TopicSpec]: ...

    def shortest_run(self, values: Mapping[str, ParameterValue]) -> ShortestRun:
        """The least ``duration`` of a run of ``values`` (:func:`check_duration`)."""
        ...

    def run(self, values: Mapping[str, ParameterValue], segment_s: float | None = None) -> Run:
        """The offline run: what the live nodes would publish, as segments of about
        ``segment_s`` simulated seconds (default: :data:`DEFAULT_SEGMENT_S` for a run
        simulated as it is written, one segment for a run simulated whole). Bad input fails
        here or at the first segment, before a bag is made of it."""
        ...

    def held_run(
        self, values: Mapping[str, ParameterValue], messages: bool = True
    ) -> HeldRun | None:
        """What a run of ``values`` holds in memory at its peak if it is simulated whole
        (``messages``: with every message's columns, as :meth:`run` makes them; else one
        point of :meth:`sweep`); None if it streams (:mod:`vib_twin.resources`)."""
        ...

    def sweep_spec(self, parameter: str) -> ParameterSpec:
        """What a point of a sweep of ``parameter`` may be (refuses a parameter that
        cannot be swept), so every point is checked before any runs."""
        ...

    def sweep(
        self, values: Mapping[str, ParameterValue], parameter: str, points: Sequence[float]
    ) -> list[SweepPoint]: ...

    def analyze(self, bag: Bag, **options: float) -> dict[str, Any]: ...

    def summary(self, result: dict[str, Any]) -> str: ...

    def report(self, bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
        """What the run's page shows of ``analyze``'s result (``vib-twin report``)."""
        ...


# Physical bounds shared by every twin (each twin's schema has the rest beside its keys).
RUN_S = 1e8  # longest run, s (~3 years: any durability test)
TIMEOUT_S = 3600.0  # longest wait or timeout, s: a peer silent for an hour is not coming


def imu_variance_specs(acceleration: float, rate: float, orientation: float) -> list[ParameterSpec]:
    """The three ``imu.*_variance`` parameters (REP-145) with these defaults: at most the
    square of an IMU's full scale (100 m/s^2, 10 rad/s, pi rad)."""
    return [
        spec("imu.linear_acceleration_variance", acceleration, "(m/s^2)^2", 0.0, 1e4),
        spec("imu.angular_velocity_variance", rate, "(rad/s)^2", 0.0, 100.0),
        spec("imu.orientation_variance", orientation, "rad^2", 0.0, 10.0),
    ]


def noise_seed_spec() -> ParameterSpec:
    """``noise_seed``: white sensor noise of the stated variances, reproducible from the seed
    (:mod:`vib_twin.sensor_noise`); -1, the default, publishes the model's values as they are."""
    return spec("noise_seed", NO_NOISE, "", NO_NOISE, SEED_MAX, description="-1: no noise")


def spec(
    name: str,
    default: ParameterValue,
    unit: str = "",
    low: float | None = None,
    high: float | None = None,
    strict: bool = False,
    **extra: Any,
) -> ParameterSpec:
    """A parameter of its default's kind; ``strict``: the minimum ``low`` is exclusive.

    A number has physical bounds, ``low`` and ``high`` both (the range a vibration engineer
    accepts for machines of the twin's class): what is outside them is refused by name."""
    if isinstance(default, list):
        numbers = all(isinstance(v, float | int) for v in default)
        kind = ParameterKind.FLOAT_ARRAY if numbers else ParameterKind.STRING_ARRAY
    else:
        kind = {bool: ParameterKind.BOOL, int: ParameterKind.INT, float: ParameterKind.FLOAT,
                str: ParameterKind.STRING}[type(default)]  # fmt: skip
    numeric = kind in (ParameterKind.FLOAT, ParameterKind.FLOAT_ARRAY, ParameterKind.INT)
    if numeric and not (low is not None and high is not None and low < high):
        raise ValueError(f"parameter {name}: a number needs both physical bounds, low < high")
    return ParameterSpec(
        name, kind, default, unit, minimum=low, maximum=high, exclusive_minimum=strict, **extra
    )


def scenarios_path(values: Mapping[str, ParameterValue], packaged: str) -> Path:
    """``scenarios_file`` if given, else the packaged file ``packaged`` in config/."""
    given = str(values["scenarios_file"])
    return Path(given) if given else config_dir() / packaged


def scenario_named(scenarios: Mapping[str, T], name: str, path: Path) -> T:
    if name not in scenarios:
        raise ConfigError(
            f"scenario = {name!r} is not defined in {path}; valid: {', '.join(sorted(scenarios))}"
        )
    return scenarios[name]


def config_text(
    system: SystemName, scenario: str, values: Mapping[str, ParameterValue], **extra: Any
) -> str:
    """What ran, recorded in every bag on /vib_twin/config (YAML)."""
    doc = {"system": system.value, "scenario": scenario, "vib_twin_version": __version__}
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml: the same text, faster
    return str(yaml.dump(doc | {"parameters": values, **extra}, Dumper=dumper, sort_keys=True))


def imu_variances(values: Mapping[str, ParameterValue]) -> tuple[float, float, float]:
    """The IMU messages' orientation, angular velocity and linear acceleration variances."""
    return (
        as_float(values, "imu.orientation_variance"),
        as_float(values, "imu.angular_velocity_variance"),
        as_float(values, "imu.linear_acceleration_variance"),
    )


def row_messages(
    columns: Callable[..., Sequence[tuple[str, MessageColumns]]], ns: int, *row: Values
) -> list[tuple[str, Any]]:
    """A live node's messages of one sample stamped ``ns``: message 0 of each topic's
    ``columns`` (the offline run's layouts) of the one-row arrays ``row``."""
    stamps = np.array([ns], dtype=np.int64)
    arrays = (np.asarray(r, dtype=np.float64)[None, :] for r in row)
    return [(topic, c.message(0)) for topic, c in columns(stamps, *arrays)]


DEFAULT_SEGMENT_S = 1.0  # simulated s per segment: a few MB of encoded messages


def segment_steps(segment_s: float | None, step_s: float) -> int:
    """Time steps per segment of ``segment_s`` seconds (at least one)."""
    seconds = DEFAULT_SEGMENT_S if segment_s is None else segment_s
    if not (math.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"segment length {seconds!r} s; it must be > 0")
    return max(1, round(seconds / step_s))


def column_segments(
    topics: Sequence[tuple[str, MessageColumns]], segment_s: float | None, step_s: float
) -> Iterator[Segment]:
    """Columns of a whole run (every topic one message per time step of ``step_s``, in
    publishing order) as segments of ``segment_s``; None: one segment, since the columns
    are in memory already and the writer encodes them a chunk at a time."""
    n = len(topics[0][1])
    steps = n if segment_s is None else segment_steps(segment_s, step_s)
    for start in range(0, n, max(1, steps)):
        stop = min(n, start + steps)
        yield Segment(encoded([(t, rows(c, start, stop)) for t, c in topics]), stop - start)


def encoded(topics: Sequence[tuple[str, MessageColumns]]) -> tuple[TopicBatch, ...]:
    """Each topic's columns as a batch, in the given order (encoded where written)."""
    return tuple(TopicBatch(t, c.stamp_ns, columns=c) for t, c in topics)


def refuse_options(system: SystemName, options: Mapping[str, float]) -> None:
    """Analysis options are per twin; a twin without them says so, naming the options as
    ``vib-twin analyze`` takes them, instead of ignoring them."""
    if options:
        given = ", ".join("--" + key.replace("_", "-") for key in sorted(options))
        raise ConfigError(f"{given} does not apply to {system.value} bags: they take no options")


def check_swept(system: SystemName, parameter: str, valid: Sequence[str]) -> None:
    """``--param`` of a sweep names one of the twin's design parameters."""
    if parameter not in valid:
        raise ConfigError(
            f"--param {parameter!r} cannot be swept for {system.value}; valid: {', '.join(valid)}"
        )


def duration_spec(shortest: str) -> ParameterSpec:
    """A twin's ``duration``: 0 runs the whole scenario; a run is ``shortest`` at least
    (:func:`check_duration`: the minimum depends on the rates)."""
    whole = "the whole scenario"
    return spec("duration", 0.0, "s", 0.0, RUN_S, True, zero_means=whole, description=shortest)


@dataclass(frozen=True)
class ShortestRun:
    """The least ``duration`` a twin's run is made of, and what sets it (said on refusal)."""

    seconds: float
    why: str  # e.g. "2 samples at rate_hz = 1000 Hz"


def two_samples(step_s: float, rate: str) -> ShortestRun:
    """The start and one step of ``step_s`` (set by ``rate``): the least any run holds."""
    return ShortestRun(step_s, f"2 samples at {rate}")


def check_duration(
    system: SystemName,
    values: Mapping[str, ParameterValue],
    shortest: ShortestRun,
    name: str = "duration",
) -> None:
    """A ``duration`` (0: the whole scenario) no shorter than ``shortest``, refused under
    ``name``: the parameter, or the command-line option the user gave it by."""
    duration = as_float(values, "duration")
    # within rounding of the minimum is the minimum: the twins round duration to whole steps
    if 0.0 < duration < shortest.seconds * (1.0 - 1e-9):
        option = name.startswith("-")
        given = f"{name} {duration:g} s" if option else f"{name} = {duration:g}"
        whole = f"{name} 0" if option else f"{name} = 0"
        raise ConfigError(
            f"{given} is too short: {system.value} needs at least {shortest.seconds:g} s "
            f"({shortest.why}); {whole} runs the whole scenario"
        )


def load_values(
    system: TwinSystem, config: Path | None, overrides: Mapping[str, Any]
) -> dict[str, ParameterValue]:
    """Validated parameters: schema defaults < packaged params file < ``config`` < ``overrides``."""
    default_file = config_dir() / system.params_file
    values = system.schema.validate(params_file_values(system, default_file), str(default_file))
    if config is not None:
        values |= system.schema.check(params_file_values(system, config), str(config))
    values |= system.schema.check(overrides, "--set")
    return values


def params_file_values(system: TwinSystem, path: Path) -> dict[str, Any]:
    """The system node's parameters plus its companions' (optional), prefixed by node."""
    raw = load_params_file(path, system.node_name)
    for node in system.companion_nodes:
        if node in read_yaml(path):
            raw |= {f"{node}.{k}": v for k, v in load_params_file(path, node).items()}
    return raw


def check_supports_span_a_plane(
    keys: str, what: str, xs: Sequence[float], ys: Sequence[float], carried: str
) -> None:
    """Supports (mounts, air springs) on one line or one point leave the body free to roll
    about that line: refused, naming the keys and the positions."""
    xy = np.array([xs, ys], dtype=float).T
    spread = np.linalg.svd(xy - xy.mean(axis=0), compute_uv=False)
    if len(xs) < 3 or spread[-1] <= 1e-6 * spread[0]:
        raise ConfigError(
            f"{keys} = {list(xs)!r}/{list(ys)!r} m: the {what} are collinear or coincident; "
            f"at least 3 not on one line are needed to carry {carried}"
        )
