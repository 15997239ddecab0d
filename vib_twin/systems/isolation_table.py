"""The isolation-table twin: config -> model, scenario -> stage trajectory, samples -> topics."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vib_twin.config import (
    ParameterSpec,
    ParameterValue,
    Schema,
    as_float,
    as_floats,
    coerce,
    read_yaml,
)
from vib_twin.errors import ConfigError, VibTwinError
from vib_twin.excitation.stage import (
    STAGE_JOINTS,
    AxisMove,
    StageTrajectory,
    plan_moves,
    raster_scan,
    sine_trajectory,
)
from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.isolation_table import (
    DOF_NAMES,
    IsolationTableModel,
    IsolationTableParameters,
    Isolator,
    MovingMass,
    TableSimulation,
    box_inertia,
)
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
    stamp,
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

# Physical bounds (`vib-twin params` lists them): isolated tables and machine bases,
# from an optical breadboard to a lithography stage's granite. Positions: within the table's
# span about its centre of gravity; inertias: mass x (up to the span)^2.
SPAN_M = 20.0  # bound of every position coordinate and dimension, m
TABLE_KG = (1.0, 1e5)

SCHEMA = Schema(
    [
        spec("scenario", "lcd_inspection_diagonal"),
        spec(
            "scenarios_file", "", description="path or '' (bounds: vib-twin params isolation_table)"
        ),
        duration_spec("at least 2 samples (1 / rate_hz)"),
        spec("rate_hz", 1000.0, "Hz", 10.0, 100000.0),
        spec("real_time_factor", 1.0, "", 1e-3, 1000.0, zero_means="as fast as possible"),
        spec("wait_for_subscribers", 0, "", 0, 1000),
        spec("wait_timeout", 10.0, "s", 1e-3, TIMEOUT_S),
        spec("table_frame", "table_link"),
        spec("table_mass", 4400.0, "kg", *TABLE_KG),
        spec("table_length", 2.0, "m", 0.01, SPAN_M),
        spec("table_width", 1.0, "m", 0.01, SPAN_M),
        spec("table_thickness", 0.3, "m", 0.01, SPAN_M),
        spec(
            "table_inertia",
            [0.0, 0.0, 0.0],
            "kg*m^2",
            1e-3,
            1e7,
            zero_means="all three: a uniform box of table_mass and the table's dimensions",
        ),
        spec("isolator_x", [1.0, 1.0, -1.0, -1.0], "m", -SPAN_M, SPAN_M),
        spec("isolator_y", [0.5, -0.5, 0.5, -0.5], "m", -SPAN_M, SPAN_M),
        spec("isolator_z", [-0.15, -0.15, -0.15, -0.15], "m", -SPAN_M, SPAN_M),
        spec("isolator_stiffness", 570000.0, "N/m", 100.0, 1e9),
        spec("isolator_damping", 5700.0, "N*s/m", 0.0, 1e7),
        spec("preload_stiffness", True),
        *imu_variance_specs(1e-8, 1e-10, 1e-10),
        noise_seed_spec(),
    ]
)
STAGE_SCHEMA = Schema(SCHEMA.specs[k] for k in ("scenario", "scenarios_file", "rate_hz"))

CLOCK_TOPIC = "/clock"
TABLE_IMU_TOPIC = "/table/imu"
TABLE_JOINT_TOPIC = "/table/joint_states"
STAGE_JOINT_TOPIC = "/xy_stage/joint_states"
TRAJECTORY_TOPIC = "/xy_stage/trajectory"
SWEEP_PARAMETERS = ("isolator_stiffness", "isolator_damping", "table_mass", "stage_acceleration")
# a sweep's scale of every move's acceleration and jerk (the scenario's moves are bounded too)
STAGE_ACCELERATION = spec(
    "stage_acceleration", 1.0, "", 0.01, 100.0, description="scale of the moves' accelerations"
)


# What a scenarios file may say, with physical bounds: the stage's moving masses, its motion
# (a sine, moves or a raster of trapezoidal or S-curve strokes) and the settling time after.
SCENARIO_SCHEMA = Schema([spec("description", ""), spec("settle_time", 0.0, "s", 0.0, TIMEOUT_S)])
MASS_SCHEMA = Schema(
    [
        spec("name", ""),
        spec("mass", 1.0, "kg", 1e-3, TABLE_KG[1]),
        spec("height", 0.0, "m", -SPAN_M, SPAN_M),
        spec("x_joint", "", choices=STAGE_JOINTS),
        spec("y_joint", "", choices=STAGE_JOINTS),
        spec("x", 0.0, "m", -SPAN_M, SPAN_M),
        spec("y", 0.0, "m", -SPAN_M, SPAN_M),
    ]
)
MOTION_TYPES = ("sine", "moves", "raster")
SINE_SCHEMA = Schema(
    [
        spec("type", "sine", choices=MOTION_TYPES),
        spec("joint", "stage_x", choices=STAGE_JOINTS),
        spec("amplitude", 0.1, "m", 1e-6, SPAN_M),
        spec("omega", 1.0, "rad/s", 1e-3, 1e4),
        spec("phase", 0.0, "rad", -2 * math.pi, 2 * math.pi),
        spec("duration", 1.0, "s", 1e-3, RUN_S),
        spec("step", 0.001, "s", 1e-6, 1.0),
    ]
)
MOVE_SCHEMA = Schema(
    [
        spec("stroke", 0.1, "m", 1e-6, SPAN_M),
        spec("speed", 0.1, "m/s", 1e-6, 10.0),
        spec("acceleration", 0.5, "m/s^2", 1e-6, 100.0),  # linear motors: to ~10 g
        spec("jerk", 10.0, "m/s^3", 1e-3, 1e6),
        spec("dwell_after", 0.0, "s", 0.0, TIMEOUT_S),
        spec("dwell_before", 0.0, "s", 0.0, TIMEOUT_S),
    ]
)
MOTION_SCHEMA = Schema(
    [
        *(spec(f"start.{j}", 0.0, "m", -SPAN_M, SPAN_M) for j in STAGE_JOINTS),
        spec("lines", 1, "", 1, 10000),
    ]
)


@dataclass(frozen=True)
class TableScenario:
    name: str
    description: str
    masses: tuple[MovingMass, ...]
    motion: Mapping[str, Any]
    settle_time: float

    def trajectory(self, acceleration_scale: float = 1.0) -> StageTrajectory:
        """The planned stage motion (``acceleration_scale`` for sweeps of the stage's
        acceleration: every move's acceleration, and jerk, scaled by it); every position
        on the table's span."""
        return check_on_table(self._planned(acceleration_scale), f"scenario '{self.name}'")

    def _planned(self, acceleration_scale: float) -> StageTrajectory:
        where = f"scenario '{self.name}': motion"
        m = self.motion
        kind = m.get("type")
        try:
            if kind == "sine":
                sine: dict[str, Any] = SINE_SCHEMA.check(m, where)
                _require(sine, ("joint", "amplitude", "omega", "phase", "duration"), where)
                return sine_trajectory(
                    sine["joint"], sine["amplitude"], sine["omega"], sine["phase"],
                    sine["duration"], step=sine.get("step", 0.001),
                )  # fmt: skip
            if kind == "moves":
                moves = m.get("moves", {})
                if not isinstance(moves, Mapping):
                    raise ConfigError(f"{where}: moves must map stage joints to lists of moves")
                unknown = set(moves) - set(STAGE_JOINTS)
                if unknown:
                    raise ConfigError(
                        f"{where}: moves for unknown joints {sorted(unknown)}; "
                        f"valid: {STAGE_JOINTS}"
                    )
                start = _stage_start(m, ("type", "start", "moves"), where)
                plans = [
                    [_move(spec, acceleration_scale, where) for spec in moves.get(j, [])]
                    for j in STAGE_JOINTS
                ]
                return plan_moves(STAGE_JOINTS, plans, start)
            if kind == "raster":
                start = _stage_start(m, ("type", "start", "lines", "scan", "step"), where)
                lines = MOTION_SCHEMA.check({"lines": m["lines"]}, where)
                return raster_scan(
                    _move(m["scan"], acceleration_scale, f"{where}.scan"),
                    _move(m["step"], acceleration_scale, f"{where}.step"),
                    int(as_float(lines, "lines")),
                    start,
                )
        except KeyError as exc:
            raise ConfigError(f"scenario '{self.name}': motion lacks key {exc}") from None
        except ConfigError:
            raise
        except VibTwinError as exc:
            raise ConfigError(f"scenario '{self.name}': {exc}") from None
        raise ConfigError(
            f"scenario '{self.name}': motion type = {kind!r}; valid: {', '.join(MOTION_TYPES)}"
        )


def check_on_table(trajectory: StageTrajectory, where: str) -> StageTrajectory:
    """``trajectory`` if the stage stays on the table's span, at most as fast and as hard
    as a stage's move may be (:data:`MOVE_SCHEMA`), else a ConfigError naming the joint:
    a planned scenario's and a received trajectory message's alike."""
    limits = (
        ("reaches", "m from the table's centre", SPAN_M, np.abs(trajectory.position).max(axis=0)),
        ("moves at", "m/s", MOVE_SCHEMA.specs["speed"].maximum, trajectory.peak_speed()),
        ("accelerates at", "m/s^2", MOVE_SCHEMA.specs["acceleration"].maximum,
         trajectory.peak_acceleration()),
    )  # fmt: skip
    for what, unit, limit, peaks in limits:
        for joint, peak in zip(trajectory.joint_names, peaks, strict=True):
            if limit is not None and not peak <= limit * (1.0 + 1e-9):  # rounding at a limit
                raise ConfigError(
                    f"{where}: the stage's {joint} {what} {float(peak):.6g} {unit}; "
                    f"valid: at most {limit:g}"
                )
    return trajectory


def _require(raw: Mapping[str, Any], keys: Sequence[str], where: str) -> None:
    missing = [k for k in keys if k not in raw]
    if missing:
        raise ConfigError(f"{where} lacks {', '.join(repr(k) for k in missing)}")


def _stage_start(motion: Mapping[str, Any], keys: Sequence[str], where: str) -> list[float]:
    """The stage's start position per joint (m, 0 if not given), on the table's span; the
    motion's other keys are ``keys``."""
    unknown = sorted(str(k) for k in set(motion) - set(keys))
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown}; valid: {', '.join(keys)}")
    start = motion.get("start", {})
    if not isinstance(start, Mapping):
        raise ConfigError(f"{where}: start must map stage joints to positions (m)")
    given = {f"start.{j}": v for j, v in start.items()}
    checked = MOTION_SCHEMA.validate(given, where)  # a joint not given starts at 0
    return [as_float(checked, f"start.{j}") for j in STAGE_JOINTS]


def _move(spec: Any, acceleration_scale: float, where: str) -> AxisMove:
    """An AxisMove from config: ``stroke`` is a length (> 0 m), ``direction`` +1 or -1."""
    if not isinstance(spec, Mapping):
        raise ConfigError(f"{where}: a move is a mapping of stroke, speed, acceleration, ...")
    fields = {k: v for k, v in spec.items() if not (k == "jerk" and v is None)}
    stroke = fields.get("stroke")
    direction = fields.pop("direction", 1)
    if isinstance(stroke, bool) or not isinstance(stroke, int | float) or not stroke > 0:
        raise ConfigError(
            f"move {dict(spec)}: stroke = {stroke!r} m is invalid; a stroke is a length "
            "> 0 m (give direction: -1 to move towards -x or -y)"
        )
    if direction not in (1, -1) or isinstance(direction, bool):
        raise ConfigError(f"move {dict(spec)}: direction = {direction!r}; valid: 1, -1")
    checked: dict[str, Any] = MOVE_SCHEMA.check(fields, f"{where}: move {dict(spec)}")
    _require(checked, ("stroke", "speed", "acceleration"), f"{where}: move {dict(spec)}")
    checked["stroke"] = direction * checked["stroke"]
    move = AxisMove(**checked)
    if acceleration_scale != 1.0:
        jerk = None if move.jerk is None else move.jerk * acceleration_scale
        move = replace(move, acceleration=move.acceleration * acceleration_scale, jerk=jerk)
    return move


def load_scenarios(path: Path) -> dict[str, TableScenario]:
    """The scenarios of a scenarios file; their masses and settling times within the
    physical bounds of :data:`MASS_SCHEMA` and :data:`SCENARIO_SCHEMA` (the motion is
    checked where it is planned, :meth:`TableScenario.trajectory`)."""
    document = read_yaml(path)
    if not isinstance(document, Mapping):
        raise ConfigError(f"{path}: expected a mapping of scenario names")
    scenarios = {}
    for name, raw in document.items():
        where = f"{path}: scenario '{name}'"
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{where} must be a mapping")
        motion = raw.get("motion")
        if not isinstance(motion, Mapping):
            raise ConfigError(f"{where}: motion must be a mapping (type: sine, moves or raster)")
        masses = raw.get("masses", [])
        if not isinstance(masses, list):
            raise ConfigError(f"{where}: masses must be a list of moving masses")
        fields = {k: v for k, v in raw.items() if k not in ("motion", "masses")}
        checked: dict[str, Any] = SCENARIO_SCHEMA.check(fields, where)
        scenarios[str(name)] = TableScenario(
            name=str(name),
            description=str(checked.get("description", "")),
            masses=tuple(_moving_mass(m, f"{where}: masses[{i}]") for i, m in enumerate(masses)),
            motion=dict(motion),
            settle_time=float(checked.get("settle_time", 0.0)),
        )
    return scenarios


def _moving_mass(raw: Any, where: str) -> MovingMass:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where} must be a mapping (name, mass, height, ...)")
    given = {k: v for k, v in raw.items() if not (k in ("x_joint", "y_joint") and v is None)}
    checked: dict[str, Any] = MASS_SCHEMA.check(given, where)
    _require(checked, ("name", "mass", "height"), where)
    return MovingMass(**checked)


SCENARIOS_FILE = "isolation_table_scenarios.yaml"


def scenario_from(values: Mapping[str, ParameterValue]) -> TableScenario:
    path = scenarios_path(values, SCENARIOS_FILE)
    return scenario_named(load_scenarios(path), str(values["scenario"]), path)


def parameters_from(
    values: Mapping[str, ParameterValue], masses: tuple[MovingMass, ...]
) -> IsolationTableParameters:
    xs, ys, zs = (as_floats(values, f"isolator_{axis}") for axis in "xyz")
    if not len(xs) == len(ys) == len(zs):
        raise ConfigError(
            f"isolator_x, isolator_y, isolator_z have {len(xs)}, {len(ys)}, {len(zs)} values; "
            "one per isolator in each"
        )
    check_supports_span_a_plane("isolator_x/isolator_y", "isolators", xs, ys, "the table")
    k, c = as_float(values, "isolator_stiffness"), as_float(values, "isolator_damping")
    isolators = tuple(Isolator(x, y, z, k, c, k, c) for x, y, z in zip(xs, ys, zs, strict=True))
    inertia = as_floats(values, "table_inertia")
    if len(inertia) != 3:
        raise ConfigError(f"table_inertia has {len(inertia)} values; give 3 (x, y, z) or zeros")
    box = (as_float(values, f"table_{d}") for d in ("mass", "length", "width", "thickness"))
    principal = box_inertia(*box) if all(i == 0.0 for i in inertia) else tuple(inertia)
    return IsolationTableParameters(
        table_mass=as_float(values, "table_mass"),
        table_inertia=(principal[0], principal[1], principal[2]),
        isolators=isolators,
        masses=masses,
        preload_stiffness=bool(values["preload_stiffness"]),
    )


def trajectory_message(trajectory: StageTrajectory) -> JointTrajectory:
    """The planned move as trajectory_msgs/JointTrajectory (points at every breakpoint)."""
    msg = JointTrajectory()
    msg.header.stamp = stamp(0)
    msg.joint_names = list(trajectory.joint_names)
    for k, t in enumerate(trajectory.time):
        ns = int(round(float(t) * 1e9))
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in trajectory.position[k]]
        point.velocities = [float(v) for v in trajectory.velocity[k]]
        point.accelerations = [float(v) for v in trajectory.acceleration[k]]
        point.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        msg.points.append(point)
    return msg


def trajectory_from_message(msg: Any) -> StageTrajectory:
    """The stage motion a JointTrajectory describes (cubic Hermite between its points).

    Refuses what cannot be a stage move, naming the message field."""
    names = tuple(str(n) for n in msg.joint_names)
    unknown = set(names) - set(STAGE_JOINTS)
    if unknown:
        raise VibTwinError(
            f"{TRAJECTORY_TOPIC}: joint_names {sorted(unknown)} are not stage joints; "
            f"valid: {', '.join(STAGE_JOINTS)}"
        )
    if not msg.points:
        raise VibTwinError(f"{TRAJECTORY_TOPIC}: the trajectory has no points")
    n = len(names)
    for i, p in enumerate(msg.points):
        if len(p.positions) != n or len(p.velocities) != n:
            raise VibTwinError(
                f"{TRAJECTORY_TOPIC}: point {i} has {len(p.positions)} positions and "
                f"{len(p.velocities)} velocities for {n} joints"
            )
        if not 0 <= p.time_from_start.nanosec < 1_000_000_000:
            raise VibTwinError(
                f"{TRAJECTORY_TOPIC}: point {i} time_from_start.nanosec = "
                f"{p.time_from_start.nanosec}; it must be < 1e9"
            )
    times = (
        np.array(
            [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in msg.points],
            dtype=np.int64,
        ).astype(np.float64)
        * 1e-9
    )
    pos = np.array([list(p.positions) for p in msg.points], dtype=float)
    vel = np.array([list(p.velocities) for p in msg.points], dtype=float)
    acc = np.array(
        [list(p.accelerations) if len(p.accelerations) == n else [0.0] * n for p in msg.points],
        dtype=float,
    )
    try:
        return check_on_table(StageTrajectory(names, times, pos, vel, acc), TRAJECTORY_TOPIC)
    except ConfigError:
        raise
    except VibTwinError as exc:
        raise VibTwinError(f"{TRAJECTORY_TOPIC}: {exc}") from None


def rpy_quaternions(rpy: FloatArray) -> FloatArray:
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) for every row of ``rpy`` (N, 3): (N, 4)."""
    hr, hp, hy = (rpy[:, i] / 2 for i in range(3))
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def rpy_matrices(rpy: FloatArray) -> FloatArray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for every row of ``rpy`` (N, 3): (N, 3, 3)."""
    r, p, y = (rpy[:, i] for i in range(3))

    def about(axis: int, angle: FloatArray) -> FloatArray:
        # filled in place: stacking its nine columns was most of the live node's work per sample
        m = np.zeros((angle.shape[0], 3, 3))
        i, j = [k for k in range(3) if k != axis]
        c, s = np.cos(angle), np.sin(angle)
        m[:, axis, axis] = 1.0
        m[:, i, i], m[:, j, j] = c, c
        # R_y = [[c, 0, s], [0, 1, 0], [-s, 0, c]]: about y the sine's signs swap
        m[:, i, j], m[:, j, i] = (s, -s) if axis == 1 else (-s, s)
        return m

    rx, ry, rz = about(0, r), about(1, p), about(2, y)
    result: FloatArray = rz @ ry @ rx
    return result


def stage_setpoints(stamps: StampArray, trajectory: StageTrajectory) -> JointStateColumns:
    """/xy_stage/joint_states at ``stamps`` (``stage_trajectory`` live): the planned motion."""
    q, qd, _ = trajectory.evaluate(stamps * 1e-9)
    return JointStateColumns(stamps, trajectory.joint_names, q, qd)


def held_run(twin: IsolationTableTwin, trajectory: StageTrajectory, messages: bool) -> HeldRun:
    """What the run holds at its peak (:mod:`vib_twin.resources`), per sample: the
    simulation's time and its rows of x, x', x'' (1 + 3 x 6 DOFs); with its ``messages``
    (:meth:`IsolationTableTwin.run_columns`) also the stamps, the stage's setpoints (q, q'
    per stage joint), gravity added to the translations (3) and the rotation matrices as
    they are made (:func:`rpy_matrices`: three axis rotations and two products, 5 x 9), else
    (a sweep point) the settling analysis's copies of the time and of one DOF's response
    (2)."""
    rate = as_float(twin.values, "rate_hz")
    floats = 1 + 3 * len(DOF_NAMES)
    floats += 1 + 2 * len(trajectory.joint_names) + 3 + 5 * 9 if messages else 2
    whole = as_float(twin.values, "duration") <= 0.0
    return HeldRun(twin.duration(trajectory), rate, floats, f"rate_hz = {rate:g} Hz", whole)


def shortest_run(values: Mapping[str, ParameterValue]) -> ShortestRun:
    rate = as_float(values, "rate_hz")
    return two_samples(1.0 / rate, f"rate_hz = {rate:g} Hz")


class IsolationTableTwin:
    """One configured isolation-table twin."""

    def __init__(
        self, values: Mapping[str, ParameterValue], acceleration_scale: float = 1.0
    ) -> None:
        check_duration(SystemName.ISOLATION_TABLE, values, shortest_run(values))
        self.values = dict(values)
        self.scenario = scenario_from(self.values)
        self.parameters = parameters_from(self.values, self.scenario.masses)
        self.acceleration_scale = acceleration_scale
        self.dt = 1.0 / as_float(self.values, "rate_hz")
        self.dt_ns = 1e9 / as_float(self.values, "rate_hz")
        self.noise = run_noise(self.values)  # drawn on in sample order

    def planned_trajectory(self) -> StageTrajectory:
        """The scenario's move, as it travels on /xy_stage/trajectory (ns time stamps)."""
        plan = self.scenario.trajectory(self.acceleration_scale)
        return trajectory_from_message(trajectory_message(plan))

    def model(self, trajectory: StageTrajectory) -> IsolationTableModel:
        """The table's model for this stage motion; refused if the table would tip over
        its isolators with the stage where it starts (it would run away, not vibrate)."""
        model = IsolationTableModel(self.parameters, trajectory.joint_names)
        model.check_stable(trajectory.position[0])
        return model

    def duration(self, trajectory: StageTrajectory) -> float:
        given = as_float(self.values, "duration")
        return given if given > 0 else trajectory.end_time + self.scenario.settle_time

    def simulation(self, trajectory: StageTrajectory) -> TableSimulation:
        steps = int(round(self.duration(trajectory) / self.dt))
        # the knots: the stage acceleration jumps there, RK4 splits its step on them
        return self.model(trajectory).simulation(
            trajectory.evaluate, self.dt, steps, trajectory.time
        )

    def stamp_ns(self, k: int) -> int:
        return int(round(k * self.dt_ns))

    def config_text(self) -> str:
        return config_text(SystemName.ISOLATION_TABLE, self.scenario.name, self.values)

    def table_columns(
        self, stamps: StampArray, x: FloatArray, v: FloatArray, a: FloatArray
    ) -> tuple[tuple[str, MessageColumns], ...]:
        """The node's messages of the samples stamped ``stamps`` (rows of the table's
        coordinates, rates and accelerations), in the order it publishes them."""
        gravity = a[:, :3] + np.array([0.0, 0.0, STANDARD_GRAVITY])
        rotation_t = rpy_matrices(x[:, 3:]).transpose(0, 2, 1)
        specific_force = np.matmul(rotation_t, gravity[:, :, None])[:, :, 0]
        frame, variances = str(self.values["table_frame"]), imu_variances(self.values)
        # rates of the small rotation vector are the body rates to first order
        imu = ImuColumns(
            stamps, frame, rpy_quaternions(x[:, 3:]), v[:, 3:], specific_force, variances
        )
        if self.noise is not None:
            imu = self.noise.imu(TABLE_IMU_TOPIC, imu)
        return (
            (CLOCK_TOPIC, ClockColumns(stamps)),
            (TABLE_IMU_TOPIC, imu),
            (TABLE_JOINT_TOPIC, JointStateColumns(stamps, DOF_NAMES, x, v)),
        )

    def live_messages(
        self, k: int, x: FloatArray, v: FloatArray, a: FloatArray
    ) -> list[tuple[str, Any]]:
        """The node's messages of sample ``k``: message 0 of :meth:`table_columns` of its row."""
        return row_messages(self.table_columns, self.stamp_ns(k), x, v, a)

    def run_columns(self, trajectory: StageTrajectory) -> tuple[tuple[str, MessageColumns], ...]:
        """Every message of the offline run (the run simulated whole first): the table's,
        then the stage's setpoints (``stage_trajectory`` publishes them live)."""
        x, v, a = self.simulation(trajectory).run()  # the same bits as step by step
        stamps = np.rint(np.arange(x.shape[0]) * self.dt_ns).astype(np.int64)  # stamp_ns(k)
        stage = stage_setpoints(stamps, trajectory)
        return (*self.table_columns(stamps, x, v, a), (STAGE_JOINT_TOPIC, stage))


class IsolationTableSystem:
    """Registry entry of the isolation-table twin."""

    name = SystemName.ISOLATION_TABLE
    node_name = "isolation_table_sim"
    params_file = "isolation_table.yaml"
    companion_nodes: tuple[str, ...] = ()
    schema = SCHEMA
    file_schemas: Mapping[str, Schema] = {
        "a scenario of scenarios_file": SCENARIO_SCHEMA,
        "a moving mass of a scenario (masses)": MASS_SCHEMA,
        "a sine motion (type: sine)": SINE_SCHEMA,
        "a move of a motion (moves, raster scan and step)": MOVE_SCHEMA,
        "the start and lines of a motion": MOTION_SCHEMA,
    }

    def scenario_names(self, values: Mapping[str, ParameterValue]) -> list[str]:
        return sorted(load_scenarios(scenarios_path(values, SCENARIOS_FILE)))

    def modes(self, values: Mapping[str, ParameterValue]) -> list[Mode]:
        """Modes with the stage stopped at the end of the scenario's move."""
        twin = IsolationTableTwin(values)
        trajectory = twin.planned_trajectory()
        return twin.model(trajectory).modes(trajectory.position[-1])

    def reference_modes(self) -> list[ReferenceMode]:
        return []  # seed 001 states no natural frequencies

    def shortest_run(self, values: Mapping[str, ParameterValue]) -> ShortestRun:
        return shortest_run(values)

    def topics(self) -> list[TopicSpec]:
        return [
            TopicSpec(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", SENSOR_QOS),
            TopicSpec(TABLE_IMU_TOPIC, "sensor_msgs/msg/Imu", SENSOR_QOS),
            TopicSpec(TABLE_JOINT_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(STAGE_JOINT_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(TRAJECTORY_TOPIC, "trajectory_msgs/msg/JointTrajectory", LATCHED_QOS),
            TopicSpec(CONFIG_TOPIC, "std_msgs/msg/String", LATCHED_QOS),
        ]

    def run(self, values: Mapping[str, ParameterValue], segment_s: float | None = None) -> Run:
        """The whole run simulated first (bad input fails here), then its messages encoded
        a segment at a time; the configuration and the planned trajectory lead."""
        twin = IsolationTableTwin(values)
        trajectory = twin.planned_trajectory()
        check_fits(
            self.name.value, held_run(twin, trajectory, messages=True)
        )  # before it allocates
        topics = twin.run_columns(trajectory)
        leading = (
            one_message(CONFIG_TOPIC, 0, config_message(twin.config_text())),
            one_message(TRAJECTORY_TOPIC, 0, trajectory_message(trajectory)),
        )
        return Run(leading, column_segments(topics, segment_s, twin.dt))

    def held_run(
        self, values: Mapping[str, ParameterValue], messages: bool = True
    ) -> HeldRun | None:
        twin = IsolationTableTwin(values)
        return held_run(twin, twin.planned_trajectory(), messages)

    def sweep_spec(self, parameter: str) -> ParameterSpec:
        check_swept(self.name, parameter, SWEEP_PARAMETERS)
        return STAGE_ACCELERATION if parameter == "stage_acceleration" else SCHEMA.specs[parameter]

    def sweep(
        self, values: Mapping[str, ParameterValue], parameter: str, points: Sequence[float]
    ) -> list[SweepPoint]:
        from vib_twin.analysis.isolation_table import response_metrics

        self.sweep_spec(parameter)
        result = []
        for value in points:
            scale = 1.0
            changed = dict(values)
            if parameter == "stage_acceleration":
                checked = {parameter: coerce(STAGE_ACCELERATION, value, "--values")}
                scale = as_float(checked, parameter)
            else:
                changed |= SCHEMA.check({parameter: value}, "--values")
            twin = IsolationTableTwin(changed, acceleration_scale=scale)
            trajectory = twin.planned_trajectory()
            sim = twin.simulation(trajectory)
            pos = sim.run()[0]
            result.append(
                SweepPoint(float(value), response_metrics(sim.time, pos, trajectory.end_time))
            )
        return result

    def analyze(self, bag: Bag, **options: float) -> dict[str, Any]:
        from vib_twin.analysis.isolation_table import analyze_bag

        refuse_options(self.name, options)
        return analyze_bag(bag)

    def summary(self, result: dict[str, Any]) -> str:
        from vib_twin.analysis.isolation_table import summary

        return summary(result)

    def report(self, bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
        from vib_twin.analysis.isolation_table_report import report

        return report(bag, result, rows)
