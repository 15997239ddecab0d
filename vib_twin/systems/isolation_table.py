"""The isolation-table twin: config -> model, scenario -> stage trajectory, samples -> topics."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vib_twin.config import ParameterValue, Schema, as_float, as_floats, read_yaml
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
from vib_twin.system_names import SystemName
from vib_twin.systems.base import (
    ReferenceMode,
    SweepPoint,
    check_supports_span_a_plane,
    check_swept,
    column_segments,
    config_text,
    imu_variances,
    refuse_options,
    row_messages,
    scenario_named,
    scenarios_path,
    spec,
)

if TYPE_CHECKING:
    from vib_twin.analysis.report_model import ModeRow, TwinReport
    from vib_twin.bag.reader import Bag

SCHEMA = Schema(
    [
        spec("scenario", "lcd_inspection_diagonal"),
        spec("scenarios_file", ""),
        spec("duration", 0.0, "s", 0.0),
        spec("rate_hz", 1000.0, "Hz", 10.0, 100000.0),
        spec("real_time_factor", 1.0, "", 0.0, 1000.0),
        spec("wait_for_subscribers", 0, low=0),
        spec("wait_timeout", 10.0, "s", 0.0, strict=True),
        spec("table_frame", "table_link"),
        spec("table_mass", 4400.0, "kg", 0.0, strict=True),
        spec("table_length", 2.0, "m", 0.0, strict=True),
        spec("table_width", 1.0, "m", 0.0, strict=True),
        spec("table_thickness", 0.3, "m", 0.0, strict=True),
        spec("table_inertia", [0.0, 0.0, 0.0], "kg*m^2", 0.0),
        spec("isolator_x", [1.0, 1.0, -1.0, -1.0], "m", -100.0, 100.0),
        spec("isolator_y", [0.5, -0.5, 0.5, -0.5], "m", -100.0, 100.0),
        spec("isolator_z", [-0.15, -0.15, -0.15, -0.15], "m", -100.0, 100.0),
        spec("isolator_stiffness", 570000.0, "N/m", 0.0, strict=True),
        spec("isolator_damping", 5700.0, "N*s/m", 0.0),
        spec("preload_stiffness", True),
        spec("imu.linear_acceleration_variance", 1e-8, "(m/s^2)^2", 0.0),
        spec("imu.angular_velocity_variance", 1e-10, "(rad/s)^2", 0.0),
        spec("imu.orientation_variance", 1e-10, "rad^2", 0.0),
    ]
)
STAGE_SCHEMA = Schema(SCHEMA.specs[k] for k in ("scenario", "scenarios_file", "rate_hz"))

CLOCK_TOPIC = "/clock"
TABLE_IMU_TOPIC = "/table/imu"
TABLE_JOINT_TOPIC = "/table/joint_states"
STAGE_JOINT_TOPIC = "/xy_stage/joint_states"
TRAJECTORY_TOPIC = "/xy_stage/trajectory"
SWEEP_PARAMETERS = ("isolator_stiffness", "isolator_damping", "table_mass", "stage_acceleration")


@dataclass(frozen=True)
class TableScenario:
    name: str
    description: str
    masses: tuple[MovingMass, ...]
    motion: Mapping[str, Any]
    settle_time: float

    def trajectory(self, acceleration_scale: float = 1.0) -> StageTrajectory:
        """The planned stage motion (``acceleration_scale`` for sweeps of the stage's
        acceleration: every move's acceleration, and jerk, scaled by it)."""
        m = self.motion
        kind = m.get("type")
        try:
            if kind == "sine":
                return sine_trajectory(
                    str(m["joint"]),
                    float(m["amplitude"]),
                    float(m["omega"]),
                    float(m["phase"]),
                    float(m["duration"]),
                    step=float(m.get("step", 0.001)),
                )
            start = m.get("start", {})
            if kind == "moves":
                moves = m.get("moves", {})
                unknown = set(moves) - set(STAGE_JOINTS)
                if unknown:
                    raise ConfigError(
                        f"moves for unknown joints {sorted(unknown)}; valid: {STAGE_JOINTS}"
                    )
                plans = [
                    [_move(spec, acceleration_scale) for spec in moves.get(j, [])]
                    for j in STAGE_JOINTS
                ]
                return plan_moves(
                    STAGE_JOINTS, plans, [float(start.get(j, 0.0)) for j in STAGE_JOINTS]
                )
            if kind == "raster":
                return raster_scan(
                    _move(m["scan"], acceleration_scale),
                    _move(m["step"], acceleration_scale),
                    int(m["lines"]),
                    [float(start.get(j, 0.0)) for j in STAGE_JOINTS],
                )
        except KeyError as exc:
            raise ConfigError(f"scenario '{self.name}': motion lacks key {exc}") from None
        except VibTwinError as exc:
            raise ConfigError(f"scenario '{self.name}': {exc}") from None
        raise ConfigError(
            f"scenario '{self.name}': motion type = {kind!r}; valid: sine, moves, raster"
        )


def _move(spec: Mapping[str, Any], acceleration_scale: float) -> AxisMove:
    """An AxisMove from config: ``stroke`` is a length (> 0 m), ``direction`` +1 or -1."""
    allowed = set(AxisMove.__dataclass_fields__) | {"direction"}
    unknown = set(spec) - allowed
    if unknown:
        raise ConfigError(
            f"move {dict(spec)}: unknown keys {sorted(unknown)}; valid: {sorted(allowed)}"
        )
    fields = dict(spec)
    stroke = fields.get("stroke")
    direction = fields.pop("direction", 1)
    if isinstance(stroke, bool) or not isinstance(stroke, int | float) or not stroke > 0:
        raise ConfigError(
            f"move {dict(spec)}: stroke = {stroke!r} m is invalid; a stroke is a length "
            "> 0 m (give direction: -1 to move towards -x or -y)"
        )
    if direction not in (1, -1):
        raise ConfigError(f"move {dict(spec)}: direction = {direction!r}; valid: 1, -1")
    fields["stroke"] = direction * float(stroke)
    move = AxisMove(**fields)
    if acceleration_scale != 1.0:
        jerk = None if move.jerk is None else move.jerk * acceleration_scale
        move = replace(move, acceleration=move.acceleration * acceleration_scale, jerk=jerk)
    return move


def load_scenarios(path: Path) -> dict[str, TableScenario]:
    document = read_yaml(path)
    if not isinstance(document, Mapping):
        raise ConfigError(f"{path}: expected a mapping of scenario names")
    scenarios = {}
    for name, raw in document.items():
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{path}: scenario '{name}' must be a mapping")
        try:
            masses = tuple(MovingMass(**m) for m in raw.get("masses", []))
            scenarios[str(name)] = TableScenario(
                name=str(name),
                description=str(raw.get("description", "")),
                masses=masses,
                motion=dict(raw["motion"]),
                settle_time=float(raw.get("settle_time", 0.0)),
            )
        except (TypeError, KeyError) as exc:
            raise ConfigError(f"{path}: scenario '{name}' is malformed ({exc})") from None
        if scenarios[str(name)].settle_time < 0:
            raise ConfigError(f"{path}: scenario '{name}': settle_time must be >= 0 s")
    return scenarios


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
        return StageTrajectory(names, times, pos, vel, acc)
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


class IsolationTableTwin:
    """One configured isolation-table twin."""

    def __init__(
        self, values: Mapping[str, ParameterValue], acceleration_scale: float = 1.0
    ) -> None:
        self.values = dict(values)
        self.scenario = scenario_from(self.values)
        self.parameters = parameters_from(self.values, self.scenario.masses)
        self.acceleration_scale = acceleration_scale
        self.dt = 1.0 / as_float(self.values, "rate_hz")
        self.dt_ns = 1e9 / as_float(self.values, "rate_hz")

    def planned_trajectory(self) -> StageTrajectory:
        """The scenario's move, as it travels on /xy_stage/trajectory (ns time stamps)."""
        plan = self.scenario.trajectory(self.acceleration_scale)
        return trajectory_from_message(trajectory_message(plan))

    def model(self, trajectory: StageTrajectory) -> IsolationTableModel:
        return IsolationTableModel(self.parameters, trajectory.joint_names)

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

    def scenario_names(self, values: Mapping[str, ParameterValue]) -> list[str]:
        return sorted(load_scenarios(scenarios_path(values, SCENARIOS_FILE)))

    def modes(self, values: Mapping[str, ParameterValue]) -> list[Mode]:
        """Modes with the stage stopped at the end of the scenario's move."""
        twin = IsolationTableTwin(values)
        trajectory = twin.planned_trajectory()
        return twin.model(trajectory).modes(trajectory.position[-1])

    def reference_modes(self) -> list[ReferenceMode]:
        return []  # seed 001 states no natural frequencies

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
        topics = twin.run_columns(trajectory)
        leading = (
            one_message(CONFIG_TOPIC, 0, config_message(twin.config_text())),
            one_message(TRAJECTORY_TOPIC, 0, trajectory_message(trajectory)),
        )
        return Run(leading, column_segments(topics, segment_s, twin.dt))

    def sweep(
        self, values: Mapping[str, ParameterValue], parameter: str, points: Sequence[float]
    ) -> list[SweepPoint]:
        from vib_twin.analysis.isolation_table import response_metrics

        check_swept(self.name, parameter, SWEEP_PARAMETERS)
        result = []
        for value in points:
            scale = 1.0
            changed = dict(values)
            if parameter == "stage_acceleration":
                if not value > 0:
                    raise ConfigError(f"--values: stage_acceleration scale {value!r} must be > 0")
                scale = float(value)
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
