"""The cab-seat twin: configuration -> model, scenarios -> base motion, samples -> topics."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np

from vib_twin.config import ParameterSpec, ParameterValue, Schema, as_float, read_yaml
from vib_twin.errors import ConfigError
from vib_twin.excitation.broadband import BroadbandBaseAcceleration
from vib_twin.excitation.measured import (
    COLUMN_BOUNDS,
    DRIFT_REMOVAL,
    STEP_BOUND,
    CausalDoubleIntegrator,
    load_base_motion_csv,
    resample,
)
from vib_twin.excitation.road import ISO8608_GD_N0, HalfSineBumps, Iso8608Road, RoadProfile
from vib_twin.excitation.tractor import BaseMotion, TractorBody
from vib_twin.models.cab_seat import (
    DOF_NAMES,
    CabSeatModel,
    CabSeatParameters,
    CabSeatResponse,
    Mount,
    body_angular_velocity,
    imu_specific_force,
    orientation_quaternion,
)
from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.linear import FloatArray
from vib_twin.models.modes import Mode
from vib_twin.resources import HeldRun, check_fits
from vib_twin.ros_interface import (
    CONFIG_TOPIC,
    LATCHED_QOS,
    SENSOR_QOS,
    ClockColumns,
    ImuColumns,
    JointStateColumns,
    MessageColumns,
    TopicSpec,
    config_message,
)
from vib_twin.runs import Run, StampArray, one_message
from vib_twin.sensor_noise import run_noise
from vib_twin.system_names import SystemName
from vib_twin.systems.base import (
    RUN_S,
    TIMEOUT_S,
    ReferenceMode,
    ShortestRun,
    SweepPoint,
    check_duration,
    check_supports_span_a_plane,
    check_swept,
    column_segments,
    config_text,
    duration_spec,
    imu_variance_specs,
    imu_variances,
    noise_seed_spec,
    refuse_options,
    row_messages,
    scenario_named,
    scenarios_path,
    spec,
    two_samples,
)

if TYPE_CHECKING:
    from vib_twin.analysis.report_model import ModeRow, TwinReport
    from vib_twin.bag.reader import Bag

# Physical bounds (`vib-twin params` lists them): tractors, loaders and trucks, from a
# ride-on mower's cab to a mining truck's. Positions: within the machine's span about the
# origin; masses, stiffnesses, dampings: the class's range; inertias: mass x (0.1..3 m)^2.
SPAN_M = 10.0  # bound of every position coordinate, m
MASS_KG = (10.0, 1e4)  # a cab
SEAT_KG = (1.0, 500.0)  # a seat, and an operator on it
INERTIA_KGM2 = (0.1, 1e5)  # the cab's roll and pitch

SCHEMA = Schema(
    [
        spec("scenario", "bumps_both_sides_4p4kmh"),
        spec("scenarios_file", "", description="path or '' (bounds: vib-twin params cab_seat)"),
        spec(
            "excitation_file", "", description="CSV path or '' (bounds: vib-twin params cab_seat)"
        ),
        spec("drift_removal", "zero_phase", choices=DRIFT_REMOVAL),
        spec("excitation_highpass", 0.2, "Hz", 0.01, 20.0),
        spec("base_excitation", "scenario", choices=("scenario", "mount_imu")),
        spec(
            "mount_imu_topics",
            [f"/cab/mount_{i}/imu" for i in range(1, 5)],
            description="one sensor_msgs/Imu topic per mount, in mount order",
        ),
        spec("idle_timeout", 2.0, "s", 1e-3, TIMEOUT_S),
        duration_spec("at least 2 samples (1 / rate_hz); a broadband record 1 / f_high"),
        spec("rate_hz", 1000.0, "Hz", 10.0, 100000.0),
        spec("real_time_factor", 1.0, "", 1e-3, 1000.0, zero_means="as fast as possible"),
        spec("wait_for_subscribers", 0, "", 0, 1000),
        spec("wait_timeout", 10.0, "s", 1e-3, TIMEOUT_S),
        spec("cab_frame", "cab_link"),
        spec("seat_frame", "seat_link"),
        spec("cab_mass", 325.5, "kg", *MASS_KG),
        spec("cab_roll_inertia", 171.7, "kg*m^2", *INERTIA_KGM2),
        spec("cab_pitch_inertia", 174.5, "kg*m^2", *INERTIA_KGM2),
        spec("cab_cg_x", -0.968, "m", -SPAN_M, SPAN_M),
        spec("cab_cg_y", 0.0, "m", -SPAN_M, SPAN_M),
        spec("seat_mass", 18.0, "kg", *SEAT_KG),
        spec("operator_mass", 0.0, "kg", 0.0, SEAT_KG[1]),
        spec("seat_x", -1.178, "m", -SPAN_M, SPAN_M),
        spec("seat_y", 0.0, "m", -SPAN_M, SPAN_M),
        spec("seat_stiffness", 12900.0, "N/m", 100.0, 1e7),
        spec("seat_damping", 677.0, "N*s/m", 0.0, 1e6),
        spec("mount_x", [-0.25, -0.25, -1.288, -1.288], "m", -SPAN_M, SPAN_M),
        spec("mount_y", [0.348, -0.348, 0.396, -0.396], "m", -SPAN_M, SPAN_M),
        spec("mount_stiffness", [3693500.0] * 4, "N/m", 100.0, 1e9),
        spec("mount_damping", [1558.7] * 4, "N*s/m", 0.0, 1e6),
        *imu_variance_specs(1e-4, 1e-6, 1e-6),
        noise_seed_spec(),
        spec("tractor.wheelbase", 2.0, "m", 0.5, SPAN_M),
        spec("tractor.front_axle_x", 0.75, "m", -SPAN_M, SPAN_M),
        spec("tractor.front_track", 1.25, "m", 0.5, 5.0),
        spec("tractor.rear_track", 1.30, "m", 0.5, 5.0),
        spec("tractor.body_mass", 1800.0, "kg", 100.0, 1e5),
        spec("tractor.body_roll_inertia", 550.0, "kg*m^2", 1.0, 1e6),
        spec("tractor.body_pitch_inertia", 1800.0, "kg*m^2", 1.0, 1e6),
        spec("tractor.body_cg_x", -0.45, "m", -SPAN_M, SPAN_M),
        spec("tractor.front_tyre_stiffness", 180000.0, "N/m", 1e4, 1e7),
        spec("tractor.front_tyre_damping", 1500.0, "N*s/m", 10.0, 1e5),
        spec("tractor.rear_tyre_stiffness", 300000.0, "N/m", 1e4, 1e7),
        spec("tractor.rear_tyre_damping", 2500.0, "N*s/m", 10.0, 1e5),
    ]
)

# What a scenarios file may say of a scenario (its overrides are parameters: SCHEMA) and of
# the test road's bumps, with the same physical bounds.
SCENARIO_SCHEMA = Schema(
    [
        spec("description", ""),
        spec("road", "bumps", choices=("bumps", "iso8608", "broadband")),
        spec("speed", 1.0, "m/s", 0.01, 40.0),  # a creeping tractor .. a truck on a highway
        spec("sides", "both", choices=("left", "both")),
        spec("road_class", "A", choices=tuple(ISO8608_GD_N0)),
        spec("distance", 40.0, "m", 1.0, 1e4),
        spec("seed", 0, "", 0, 10**9),
        spec("psd", 0.0, "(m/s^2)^2/Hz", 1e-9, 100.0, zero_means="not broadband"),
        spec("f_low", 1.0, "Hz", 0.01, 1000.0),
        spec("f_high", 50.0, "Hz", 0.01, 1000.0),
        spec("duration", 30.0, "s", 1e-3, RUN_S),
    ]
)
BUMP_SCHEMA = Schema(
    [
        spec("height", 0.086, "m", 1e-3, 0.5),
        spec("length", 2.0, "m", 0.05, 20.0),
        spec("gap", 2.75, "m", 0.0, 100.0),
        spec("count", 3, "", 1, 1000),
        spec("start", 3.0, "m", 0.0, 1000.0),
        spec("settle", 3.0, "s", 0.0, TIMEOUT_S),
    ]
)

JOINT_TOPIC = "/cab/joint_states"
MOUNT_TOPIC = "/cab/mounts"
SEAT_IMU_TOPIC = "/seat/imu"
CAB_IMU_TOPIC = "/cab/imu"
CLOCK_TOPIC = "/clock"


@dataclass(frozen=True)
class BumpGeometry:
    height: float
    length: float
    gap: float
    count: int
    start: float
    settle: float


@dataclass(frozen=True)
class Scenario:
    """A paper test condition: road, speed, and model overrides."""

    name: str
    description: str
    road: str  # "bumps" | "iso8608" | "broadband"
    speed: float
    sides: str = "both"
    road_class: str = "A"
    distance: float = 40.0
    seed: int = 0
    psd: float = 0.0  # broadband: base acceleration PSD, (m/s^2)^2/Hz
    f_low: float = 1.0  # broadband band, Hz
    f_high: float = 50.0
    duration: float = 30.0  # broadband record length, s
    overrides: Mapping[str, Any] | None = None


def mounts_from(values: Mapping[str, ParameterValue]) -> tuple[Mount, ...]:
    """Mounts from the per-mount arrays; a single stiffness/damping applies to all."""
    xs, ys = _array(values, "mount_x"), _array(values, "mount_y")
    if len(xs) != len(ys):
        raise ConfigError(
            f"mount_x has {len(xs)} values but mount_y has {len(ys)}; one per mount in both"
        )
    n = len(xs)
    check_supports_span_a_plane("mount_x/mount_y", "mounts", xs, ys, "heave, roll and pitch")
    ks = _broadcast(values, "mount_stiffness", n)
    cs = _broadcast(values, "mount_damping", n)
    return tuple(Mount(x, y, k, c) for x, y, k, c in zip(xs, ys, ks, cs, strict=True))


def _array(values: Mapping[str, ParameterValue], key: str) -> list[float]:
    raw = values[key]
    return [float(v) for v in raw] if isinstance(raw, list) else [float(raw)]


def _broadcast(values: Mapping[str, ParameterValue], key: str, n: int) -> list[float]:
    items = _array(values, key)
    if len(items) == 1:
        return items * n
    if len(items) != n:
        raise ConfigError(
            f"{key} has {len(items)} values for {n} mounts; give one value (all mounts) or {n}"
        )
    return items


def parameters_from(values: Mapping[str, ParameterValue]) -> CabSeatParameters:
    """The model's parameters: each the key of its name, the mounts from the arrays."""
    names = [f.name for f in fields(CabSeatParameters) if f.name != "mounts"]
    return CabSeatParameters(mounts=mounts_from(values), **{k: as_float(values, k) for k in names})


def tractor_from(values: Mapping[str, ParameterValue]) -> TractorBody:
    fields = {
        key.removeprefix("tractor."): as_float(values, key)
        for key in values
        if key.startswith("tractor.")
    }
    return TractorBody(**fields)


def load_scenarios(path: Path) -> tuple[dict[str, Scenario], BumpGeometry]:
    """The scenarios and the bumps of a scenarios file, every value within the physical
    bounds of :data:`SCENARIO_SCHEMA` and :data:`BUMP_SCHEMA` (refused by file and key)."""
    document = read_yaml(path)
    if not isinstance(document, Mapping):
        raise ConfigError(f"{path}: expected a mapping of scenario names")
    geometry_raw = document.get("bump_geometry")
    if not isinstance(geometry_raw, Mapping):
        raise ConfigError(f"{path}: missing 'bump_geometry' mapping")
    _require(geometry_raw, BUMP_SCHEMA.specs, f"{path}: bump_geometry")
    bumps: dict[str, Any] = BUMP_SCHEMA.check(geometry_raw, f"{path}: bump_geometry")
    geometry = BumpGeometry(**bumps)
    scenarios: dict[str, Scenario] = {}
    for name, raw in document.items():
        if name == "bump_geometry":
            continue
        where = f"{path}: scenario '{name}'"
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{where} must be a mapping")
        overrides = raw.get("overrides")
        if overrides is not None and not isinstance(overrides, Mapping):
            raise ConfigError(f"{where}: overrides must be a mapping of parameters")
        fields = {k: v for k, v in raw.items() if k != "overrides"}
        _require(fields, ("road", "speed"), where)
        checked: dict[str, Any] = {"description": ""} | SCENARIO_SCHEMA.check(fields, where)
        scenarios[str(name)] = Scenario(name=str(name), overrides=overrides, **checked)
    return scenarios, geometry


def _require(raw: Mapping[Any, Any], keys: Iterable[str], where: str) -> None:
    missing = [k for k in keys if k not in raw]
    if missing:
        raise ConfigError(f"{where} lacks {', '.join(repr(k) for k in missing)}")


def _same_step(time: FloatArray, dt: float) -> bool:
    """Whether the uniform grid ``time`` steps by ``dt``: within 1e-9 of it (a rate that
    close is the rate) or within the grid's rounding, whichever is wider.

    Its step is its span over its count (t[1] - t[0] of a wall-clock stamp near 1.7e9 s is
    off by an ulp of the stamp, 2e-4 of a 1 ms step); each end stamp holds EPS / 2 of its
    magnitude, so the step is known to EPS * max|t| / span (twice that here), and the
    quotient to a few EPS more.
    """
    span = float(time[-1] - time[0])
    step = span / (time.size - 1)
    eps = float(np.finfo(np.float64).eps)
    rounding = 2.0 * eps * max(abs(float(time[0])), abs(float(time[-1]))) / span + 4.0 * eps
    return abs(step - dt) <= max(1e-9, rounding) * dt


class CabSeatTwin:
    """One configured cab-seat twin: the model, its excitation and its messages."""

    def __init__(self, values: Mapping[str, ParameterValue]) -> None:
        self.values = dict(values)
        self.scenarios_path = scenarios_path(self.values, "cab_seat_scenarios.yaml")
        self.scenarios, self.bumps = load_scenarios(self.scenarios_path)
        self.scenario = self._scenario()
        if self.scenario is not None and self.scenario.overrides:
            checked = SCHEMA.check(self.scenario.overrides, f"scenario {self.scenario.name}")
            self.values |= checked
        self.parameters = parameters_from(self.values)
        self.model = CabSeatModel(self.parameters)
        self.tractor = tractor_from(self.values)
        self.dt = 1.0 / as_float(self.values, "rate_hz")
        self.dt_ns = 1e9 / as_float(self.values, "rate_hz")
        self.noise = run_noise(self.values)  # drawn on in sample order

    def _scenario(self) -> Scenario | None:
        if self.values["excitation_file"] or self.values["base_excitation"] == "mount_imu":
            return None
        return scenario_named(self.scenarios, str(self.values["scenario"]), self.scenarios_path)

    @property
    def run_name(self) -> str:
        if self.values["base_excitation"] == "mount_imu":
            return "mount_imu"
        if self.scenario is None:
            return f"file:{Path(str(self.values['excitation_file'])).name}"
        return self.scenario.name

    def _roads(self, scenario: Scenario) -> tuple[RoadProfile, RoadProfile, float]:
        """Left and right track profiles and the distance the front axle travels."""
        b = self.bumps
        wheelbase = self.tractor.wheelbase
        if scenario.road == "bumps":
            bumps = HalfSineBumps(
                height=b.height, length=b.length, gap=b.gap, count=b.count, start=b.start
            )
            distance = bumps.end + wheelbase + b.settle * scenario.speed
            left, right = bumps.tracks(cast(Literal["both", "left"], scenario.sides))
            return left, right, distance
        road = Iso8608Road(
            road_class=scenario.road_class,
            length=scenario.distance + wheelbase + 1.0,
            seed=scenario.seed,
        )
        left, right = road.tracks()
        return _Shifted(left, wheelbase), _Shifted(right, wheelbase), scenario.distance

    @property
    def shortest_run(self) -> ShortestRun:
        """Two samples; a broadband record also a harmonic in its band (they are multiples
        of 1 / duration: the first reaches f_high at duration = 1 / f_high)."""
        rate = f"rate_hz = {1 / self.dt:g} Hz"
        scenario = self.scenario
        if scenario is not None and scenario.road == "broadband" and 1 / scenario.f_high > self.dt:
            band = f"{scenario.name}'s band: at most f_high = {scenario.f_high:g} Hz"
            return ShortestRun(1 / scenario.f_high, f"its lowest harmonic, 1/duration, in {band}")
        return two_samples(self.dt, rate)

    def base_motion(self) -> BaseMotion:
        """Mount base motion of the configured scenario or excitation file."""
        check_duration(SystemName.CAB_SEAT, self.values, self.shortest_run)
        duration = as_float(self.values, "duration")
        if self.scenario is None:
            measured = load_base_motion_csv(
                Path(str(self.values["excitation_file"])),
                highpass_hz=as_float(self.values, "excitation_highpass"),
                drift_removal=str(self.values["drift_removal"]),
            )
            if measured.displacement.shape[1] != self.model.n_mounts:
                raise ConfigError(
                    f"excitation_file has {measured.displacement.shape[1]} mount columns "
                    f"but the model has {self.model.n_mounts} mounts"
                )
            if not _same_step(measured.time, self.dt):
                measured = resample(measured, self.dt)
            n = measured.time.size
            if duration > 0.0:
                n = min(n, int(round(duration / self.dt)) + 1)
            time = measured.time[:n] - measured.time[0]
            return BaseMotion(time, measured.displacement[:n], measured.velocity[:n])
        if self.scenario.road == "broadband":
            broadband = BroadbandBaseAcceleration(
                psd=self.scenario.psd,
                f_low=self.scenario.f_low,
                f_high=self.scenario.f_high,
                seed=self.scenario.seed,
            )
            length = duration if duration > 0.0 else self.scenario.duration
            return broadband.mount_base_motion(self.model.n_mounts, length, self.dt)
        left, right, distance = self._roads(self.scenario)
        if duration <= 0.0:
            duration = distance / self.scenario.speed
        mount_xy = np.array([[m.x, m.y] for m in self.parameters.mounts])
        return self.tractor.mount_base_motion(
            left, right, self.scenario.speed, duration, self.dt, mount_xy
        )

    def stamp_ns(self, k: int) -> int:
        return int(round(k * self.dt_ns))

    def config_text(self) -> str:
        return config_text(SystemName.CAB_SEAT, self.run_name, self.values)

    def sample_columns(
        self,
        stamps: StampArray,
        z: FloatArray,
        zdot: FloatArray,
        zddot: FloatArray,
        q: FloatArray,
        qdot: FloatArray,
    ) -> tuple[tuple[str, MessageColumns], ...]:
        """The messages of samples stamped ``stamps`` (rows of coordinates and their rates,
        base displacement and velocity), per topic in the order the node publishes them."""
        roll, pitch = z[:, 1], z[:, 2]
        variances = imu_variances(self.values)
        quat = orientation_quaternion(roll, pitch)
        gyro = body_angular_velocity(roll, zdot[:, 2], zdot[:, 1])
        cab_f = imu_specific_force(zddot[:, 0], roll, pitch)
        seat_f = imu_specific_force(zddot[:, 3], roll, pitch)
        mounts = tuple(f"mount_{i + 1}" for i in range(q.shape[1]))
        seat_frame, cab_frame = str(self.values["seat_frame"]), str(self.values["cab_frame"])
        seat = ImuColumns(stamps, seat_frame, quat, gyro, seat_f, variances)
        cab = ImuColumns(stamps, cab_frame, quat, gyro, cab_f, variances)
        if self.noise is not None:
            seat, cab = self.noise.imu(SEAT_IMU_TOPIC, seat), self.noise.imu(CAB_IMU_TOPIC, cab)
        return (
            (CLOCK_TOPIC, ClockColumns(stamps)),
            (SEAT_IMU_TOPIC, seat),
            (CAB_IMU_TOPIC, cab),
            (JOINT_TOPIC, JointStateColumns(stamps, DOF_NAMES, z, zdot)),
            (MOUNT_TOPIC, JointStateColumns(stamps, mounts, q, qdot)),
        )

    def live_messages(self, k: int, *row: FloatArray, start_ns: int = 0) -> list[tuple[str, Any]]:
        """The messages of sample ``k`` (``row``: one row of each of :meth:`sample_columns`'
        arrays), stamped k / rate_hz after ``start_ns``: message 0 of its columns."""
        return row_messages(self.sample_columns, start_ns + self.stamp_ns(k), *row)

    def simulate(self) -> tuple[BaseMotion, CabSeatResponse]:
        motion = self.base_motion()
        return motion, self.model.simulate(motion.time, motion.displacement, motion.velocity)


class MountStream:
    """The twin driven by live mount accelerometers (``base_excitation: mount_imu``).

    Mount i's vertical base acceleration is its IMU's z specific force minus g (REP-145; the
    sensor's z axis vertical), integrated causally with drift removal
    (:class:`CausalDoubleIntegrator`, ``excitation_highpass``), then stepped through the
    same model as every other run. Equals ``vib-twin simulate --excitation-file`` of the
    same accelerations with ``drift_removal: causal`` (tested). Samples must lie on the
    ``rate_hz`` grid from the first; a missing one is bridged linearly (first-order hold,
    as the integration assumes anyway).
    """

    def __init__(self, twin: CabSeatTwin) -> None:
        self.twin = twin
        self.n = twin.model.n_mounts
        self.integrator = CausalDoubleIntegrator(
            twin.dt, as_float(twin.values, "excitation_highpass"), self.n
        )
        self.stepper: Any = None
        self.start_ns: int | None = None
        self.k = -1
        self.last_acc: FloatArray | None = None
        self.bridged = 0
        self.max_gap = as_float(twin.values, "idle_timeout")  # s of stamps

    def sample_index(self, stamp_ns: int, bridge: bool = True) -> int:
        """k of a stamp on the grid: ValueError off the grid, not after the last sample or,
        with ``bridge`` (the sample is stepped next), more than ``idle_timeout`` after it.
        A gap that long is not bridged: it would be made-up motion (a live stream quiet that
        long has ended), and a stray stamp years ahead would bridge for ever."""
        if self.start_ns is None:
            return 0
        k = round((stamp_ns - self.start_ns) / self.twin.dt_ns)
        if abs(k * self.twin.dt_ns - (stamp_ns - self.start_ns)) > 1e-3 * self.twin.dt_ns:
            raise ValueError(
                f"stamp {stamp_ns} ns is off the rate_hz = {1 / self.twin.dt:g} Hz grid"
            )
        if k <= self.k:
            raise ValueError(f"stamp {stamp_ns} ns is not after the last sample")
        gap = (k - self.k) * self.twin.dt
        if bridge and gap > self.max_gap:
            raise ValueError(
                f"stamp {stamp_ns} ns is {gap:.6g} s after the last sample; gaps longer "
                f"than idle_timeout = {self.max_gap:g} s are not bridged"
            )
        return int(k)

    def push(self, stamp_ns: int, specific_force_z: FloatArray) -> list[tuple[str, Any]]:
        """Messages of the new sample (and of any bridged gap before it)."""
        k = self.sample_index(stamp_ns)
        acc = np.asarray(specific_force_z, dtype=np.float64) - STANDARD_GRAVITY
        if self.start_ns is None:
            self.start_ns = int(stamp_ns)
        out: list[tuple[str, Any]] = []
        for j in range(self.k + 1, k + 1):
            if j < k:  # a gap: linear in between, as the first-order hold assumes
                assert self.last_acc is not None
                frac = (j - self.k) / (k - self.k)
                a_j = self.last_acc + frac * (acc - self.last_acc)
                self.bridged += 1
            else:
                a_j = acc
            q, qdot = self.integrator.step(a_j)
            if self.stepper is None:
                self.stepper = self.twin.model.stepper(self.twin.dt, q)
            else:
                self.stepper.advance(q)
            z, zdot, zddot = self.stepper.outputs(q, qdot)
            out += self.twin.live_messages(j, z, zdot, zddot, q, qdot, start_ns=self.start_ns)
        self.k, self.last_acc = k, acc
        return out


def _whole_run(twin: CabSeatTwin) -> tuple[StampArray, tuple[tuple[str, MessageColumns], ...]]:
    motion, response = twin.simulate()
    stamps = np.rint(np.arange(motion.time.size) * twin.dt_ns).astype(np.int64)  # stamp_ns(k)
    z, zdot, zddot = response.position, response.velocity, response.acceleration
    return stamps, twin.sample_columns(stamps, z, zdot, zddot, motion.displacement, motion.velocity)


def held_run(twin: CabSeatTwin, part: str = "messages") -> HeldRun | None:
    """What the run holds at its peak (:mod:`vib_twin.resources`), per sample, with m
    mounts and n DOFs: the base motion (time, q, q': 1 + 2 m), made over a road from the
    tractor body's (the front and rear road positions 2, the wheels' road and its rate
    4 + 4, the body's modal history and z, z', z'' 6 + 9); then the response (z, z', z'':
    3 n), for a sweep point (``part`` "response") with the modal history (2 n) and one
    output product (n), for the bag (``part`` "messages", :func:`_whole_run`) with the
    stamps, the IMU columns (quaternion 4, angular velocity 3, two specific forces 3 + 3)
    and the second force's temporaries (f, two sines and cosines, three components: 8).
    ``part`` "base motion": what the live node computes first. A broadband base motion
    is made one mount at a time by an inverse FFT (its spectrum, the transform and its
    work space: 3). None for an excitation file: the run is the file's length, and the
    file is read whole."""
    scenario = twin.scenario
    if scenario is None:
        return None
    broadband = scenario.road == "broadband"
    seconds = as_float(twin.values, "duration")
    whole = seconds <= 0.0
    if whole:
        seconds = scenario.duration if broadband else twin._roads(scenario)[2] / scenario.speed
    m, n = twin.model.n_mounts, len(DOF_NAMES)
    base = 1 + 2 * m
    tractor = 3 if broadband else 2 + 4 + 4 + 6 + 9
    floats = {
        "base motion": base + tractor,
        "response": base + max(tractor, 3 * n + 2 * n + n),
        "messages": base + max(tractor, 3 * n + 1 + 4 + 3 + 3 + 3 + 8),
    }[part]
    rate = f"rate_hz = {1 / twin.dt:g} Hz"
    held = "its base motion is made whole first" if part == "base motion" else ""
    return HeldRun(seconds, 1 / twin.dt, floats, rate, whole, held)


class _Shifted:
    """A road profile seen from a point ``offset`` metres further along (rear wheels start
    on the road too)."""

    def __init__(self, profile: RoadProfile, offset: float) -> None:
        self.profile = profile
        self.offset = offset
        self.length = profile.length - offset

    def height(self, s: FloatArray) -> FloatArray:
        return self.profile.height(np.asarray(s) + self.offset)

    def slope(self, s: FloatArray) -> FloatArray:
        return self.profile.slope(np.asarray(s) + self.offset)


TABLE_2 = [
    ReferenceMode("seat vertical", "seat_z", 2.18, "seed 000 Table 2 (impact test)"),
    ReferenceMode("cab rolling", "cab_roll", 16.12, "seed 000 Table 2 (impact test)"),
    ReferenceMode("cab pitching", "cab_pitch", 22.87, "seed 000 Table 2 (impact test)"),
    ReferenceMode("cab vertical", "cab_z", 34.87, "seed 000 Table 2 (impact test)"),
]


class CabSeatSystem:
    """Registry entry of the cab-seat twin."""

    name = SystemName.CAB_SEAT
    node_name = "cab_seat_sim"
    params_file = "cab_seat.yaml"
    companion_nodes: tuple[str, ...] = ()
    schema = SCHEMA
    file_schemas: Mapping[str, Schema] = {
        "a scenario of scenarios_file": SCENARIO_SCHEMA,
        "bump_geometry of scenarios_file": BUMP_SCHEMA,
        "the columns of excitation_file": Schema([*COLUMN_BOUNDS.values(), STEP_BOUND]),
    }

    def scenario_names(self, values: Mapping[str, ParameterValue]) -> list[str]:
        return sorted(load_scenarios(scenarios_path(values, "cab_seat_scenarios.yaml"))[0])

    def modes(self, values: Mapping[str, ParameterValue]) -> list[Mode]:
        return CabSeatTwin(values).model.modes()

    def reference_modes(self) -> list[ReferenceMode]:
        return list(TABLE_2)

    def shortest_run(self, values: Mapping[str, ParameterValue]) -> ShortestRun:
        return CabSeatTwin(values).shortest_run

    def topics(self) -> list[TopicSpec]:
        return [
            TopicSpec(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", SENSOR_QOS),
            TopicSpec(SEAT_IMU_TOPIC, "sensor_msgs/msg/Imu", SENSOR_QOS),
            TopicSpec(CAB_IMU_TOPIC, "sensor_msgs/msg/Imu", SENSOR_QOS),
            TopicSpec(JOINT_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(MOUNT_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(CONFIG_TOPIC, "std_msgs/msg/String", LATCHED_QOS),
        ]

    def run(self, values: Mapping[str, ParameterValue], segment_s: float | None = None) -> Run:
        """The whole base motion and response first (bad input fails here), then its
        messages encoded a segment at a time."""
        twin = CabSeatTwin(values)
        check_fits(self.name.value, held_run(twin))  # before it allocates
        _, topics = _whole_run(twin)
        config = one_message(CONFIG_TOPIC, 0, config_message(twin.config_text()))
        return Run((config,), column_segments(topics, segment_s, twin.dt))

    def held_run(
        self, values: Mapping[str, ParameterValue], messages: bool = True
    ) -> HeldRun | None:
        return held_run(CabSeatTwin(values), "messages" if messages else "response")

    def sweep_spec(self, parameter: str) -> ParameterSpec:
        check_swept(self.name, parameter, ("mount_stiffness", "mount_damping"))
        return SCHEMA.specs[parameter]

    def sweep(
        self, values: Mapping[str, ParameterValue], parameter: str, points: Sequence[float]
    ) -> list[SweepPoint]:
        from vib_twin.analysis.cab_seat import response_total_power

        self.sweep_spec(parameter)
        result = []
        for value in points:
            twin = CabSeatTwin(
                {**values, parameter: SCHEMA.check({parameter: value}, "--values")[parameter]}
            )
            _, response = twin.simulate()
            result.append(SweepPoint(float(value), response_total_power(response, 1.0 / twin.dt)))
        return result

    def analyze(self, bag: Bag, **options: float) -> dict[str, Any]:
        from vib_twin.analysis.cab_seat import analyze_bag

        refuse_options(self.name, options)
        return analyze_bag(bag)

    def summary(self, result: dict[str, Any]) -> str:
        from vib_twin.analysis.cab_seat import summary

        return summary(result)

    def report(self, bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
        from vib_twin.analysis.cab_seat_report import report

        return report(bag, result, rows)
