"""The pipe-joint twin: config -> model, scenario -> run (free, forced or the yaw rig), topics.

Topics (frame of every vector: the seed's housing frame {OXYZ}, X along the pipe, Y up;
the joint coordinates keep the seed's names so the numbers read as the paper's):

* ``/rig/actuator_state``: ``JointState`` ``actuator_x``, ``actuator_z``: E's X and Z
  position (m) and velocity (m/s), every control period (what the actuator sensors see).
* ``/rig/actuator_wrench``: ``WrenchStamped``, the commanded F_X, F_Z (N) at E, stamped with
  the state it answers (lockstep); offline forced runs: the applied force at E.
* ``/rig/joint_states``: ``ball_x, ball_y, ball_z, slider_x, yaw, pitch, roll`` (m, rad).
* ``/rig/constraint_efforts``: ``JointState`` ``ball_y, ball_z, pitch, roll`` efforts (N,
  N m): what the rig's structure must carry (seed Fig. 13).
* ``/yaw_test/reference``: ``JointState`` ``yaw, actuator_x, actuator_z`` desired (eqs. 2, 5).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from vib_twin.config import (
    ParameterSpec,
    ParameterValue,
    Schema,
    as_float,
    as_floats,
    read_yaml,
)
from vib_twin.errors import ConfigError
from vib_twin.models.errors import ModelError
from vib_twin.models.joint_rig import RigOutputs, RigSimulation, RigState
from vib_twin.models.linear import FloatArray
from vib_twin.models.modes import Mode
from vib_twin.models.reflexion_joint import (
    N_DOF,
    HarmonicForce,
    ReflexionJointModel,
    ReflexionJointParameters,
    paper_parameters,
)
from vib_twin.models.yaw_test import PdPositionLaw, YawReference, YawTestController
from vib_twin.resources import HeldRun, check_fits
from vib_twin.ros_interface import (
    CONFIG_TOPIC,
    LATCHED_QOS,
    SENSOR_QOS,
    ClockColumns,
    JointStateColumns,
    MessageColumns,
    TopicSpec,
    Values,
    WrenchColumns,
    config_message,
)
from vib_twin.runs import Run, Segment, StampArray, one_message
from vib_twin.sensor_noise import NO_NOISE, noise_seed, run_noise
from vib_twin.system_names import SystemName
from vib_twin.systems.base import (
    RUN_S,
    TIMEOUT_S,
    ReferenceMode,
    ShortestRun,
    SweepPoint,
    check_duration,
    column_segments,
    config_text,
    duration_spec,
    encoded,
    noise_seed_spec,
    row_messages,
    scenarios_path,
    segment_steps,
    spec,
    two_samples,
)

if TYPE_CHECKING:
    from vib_twin.analysis.report_model import ModeRow, TwinReport
    from vib_twin.bag.reader import Bag

CLOCK_TOPIC = "/clock"
ACTUATOR_STATE_TOPIC = "/rig/actuator_state"
ACTUATOR_WRENCH_TOPIC = "/rig/actuator_wrench"
JOINT_TOPIC = "/rig/joint_states"
CONSTRAINT_TOPIC = "/rig/constraint_efforts"
REFERENCE_TOPIC = "/yaw_test/reference"
JOINT_NAMES = ("ball_x", "ball_y", "ball_z", "slider_x", "yaw", "pitch", "roll")
ACTUATOR_NAMES = ("actuator_x", "actuator_z")
CONSTRAINT_NAMES = ("ball_y", "ball_z", "pitch", "roll")
REFERENCE_NAMES = ("yaw", "actuator_x", "actuator_z")
FRAME = "housing"  # the seed's {OXYZ}
CONTROLLER_NODE = "yaw_controller"
SCENARIO_KINDS = ("free", "forced", "yaw_test")
INITIAL_STATES = ("neutral", "equilibrium")

# Physical bounds (`vib-twin params` lists them): high-pressure pipe joints, from a
# hand-sized swivel to an offshore riser joint, and their test rigs. Each paper parameter:
# (unit, lowest, highest); lengths 1 mm..10 m (seals 0.1 mm..0.1 m), masses 0.1 kg..10 t,
# inertias 1e-4..1e4 kg m^2, pressures to 1 GPa (10 kbar), moduli rubber to diamond.
_PAPER_BOUNDS: dict[str, tuple[str, float, float]] = {
    "slider_mass": ("kg", 0.1, 1e4),
    "ball_mass": ("kg", 0.1, 1e4),
    "slider_inertia_x": ("kg*m^2", 1e-4, 1e4),
    "slider_inertia_y": ("kg*m^2", 1e-4, 1e4),
    "ball_inertia_x": ("kg*m^2", 1e-4, 1e4),
    "ball_inertia_y": ("kg*m^2", 1e-4, 1e4),
    "ball_radius": ("m", 1e-3, 10.0),
    "slider_bore": ("m", 1e-3, 10.0),
    "slider_outer_diameter": ("m", 1e-3, 10.0),
    "flange_bore": ("m", 1e-3, 10.0),
    "flat_face_angle": ("rad", 1e-3, 1.57),  # the model takes (0, pi/2)
    "seal_pitch_angle": ("rad", 1e-3, 1.57),
    "seal_yaw_angle": ("rad", 1e-3, 1.57),
    "loss_factor": ("", 0.0, 2.0),  # steel 1e-3 .. highly damped polymers ~2
    "back_pressure_1": ("Pa", 0.0, 1e9),
    "back_pressure_2": ("Pa", 0.0, 1e9),
    "internal_pressure": ("Pa", 0.0, 1e9),
    "e": ("m", 0.0, 10.0),
    "d": ("m", 1e-3, 10.0),
    "stroke_min": ("m", -10.0, 10.0),  # the model checks stroke_min < 0 < stroke_max
    "stroke_max": ("m", -10.0, 10.0),
    "contact_stiffness": ("N/m", 0.0, 1e14),
    "contact_damping": ("N*s/m", 0.0, 1e10),
    "seal_modulus": ("Pa", 1e5, 1.2e12),
    "seal_correction": ("", 0.1, 10.0),
    "seal_height": ("m", 1e-4, 0.1),
    "seal_thickness": ("m", 1e-4, 0.1),
    "damping_frequency": ("rad/s", 1.0, 1e6),
    "gravity": ("m/s^2", 0.0, 30.0),  # 0: no gravity; the largest planet's is ~25
}


CONTROLLER_SCHEMA = Schema(
    [
        spec("yaw_amplitude", math.pi / 18, "rad", 1e-6, 1.0),
        spec("yaw_frequency", math.pi, "rad/s", 1e-3, 1000.0),
        spec("ball_x_target", 2.326347256e-4, "m", -0.01, 0.01),
        spec("slider_target", 0.221, "m", 1e-3, 10.0),
        spec("arm", 0.137, "m", 1e-3, 10.0),
        spec("proportional_gain", 1e8, "N/m", 0.0, 1e12),
        spec("derivative_gain", 1e4, "N*s/m", 0.0, 1e9),
        spec("force_limit", 0.0, "N", 1.0, 1e9, zero_means="no limit"),
        spec("reference_rate", 1000.0, "Hz", 1.0, 1e6),
        spec("idle_timeout", 5.0, "s", 1e-3, TIMEOUT_S),
    ]
)

RIG_SCHEMA = Schema(
    [
        spec("scenario", "yaw_test"),
        spec(
            "scenarios_file", "", description="path or '' (bounds: vib-twin params reflexion_joint)"
        ),
        duration_spec("at least 2 samples (control_period; free, forced: 1 / output_rate)"),
        spec("lockstep", True),
        spec("control_period", 1e-4, "s", 1e-6, 0.1),
        spec("substeps", 10, "", 1, 1000),
        spec("command_timeout", 5.0, "s", 1e-3, TIMEOUT_S),
        spec("joint_state_rate", 1000.0, "Hz", 1.0, 1e6),
        spec("output_rate", 10000.0, "Hz", 1.0, 1e6),
        spec("real_time_factor", 1.0, "", 1e-3, 1000.0),
        spec("max_yaw", 0.7854, "rad", 1e-3, math.pi),
        spec("max_ball_x", 0.005, "m", 1e-6, 1.0),
        spec("wait_for_subscribers", 0, "", 0, 1000),
        spec("wait_timeout", 10.0, "s", 1e-3, TIMEOUT_S),
        noise_seed_spec(),
        # std of the noise on the published joint positions (m or rad): up to 2x max_ball_x
        spec("position_noise", 0.0, "m, rad", 0.0, 0.01, zero_means="no noise"),
        *(
            spec(name, float(value), *_PAPER_BOUNDS[name])
            for name, value in asdict(paper_parameters()).items()
        ),
    ]
)

# What the CLI validates: the rig's keys and the controller's under "yaw_controller."
SCHEMA = Schema(
    [
        *RIG_SCHEMA.specs.values(),
        *(replace(s, name=f"{CONTROLLER_NODE}.{s.name}") for s in CONTROLLER_SCHEMA.specs.values()),
    ]
)


@dataclass(frozen=True)
class JointScenario:
    name: str
    description: str
    kind: str  # one of SCENARIO_KINDS
    initial: str  # one of INITIAL_STATES
    duration: float  # s
    force_at_e: tuple[float, ...]  # amplitudes [F_X, F_Y, F_Z, M_X, M_Y, M_Z]
    force_frequency: float  # Hz


# What a scenarios file may say of a scenario, with physical bounds: forces at E to 10 MN
# (and moments to 10 MN m), at up to 10 kHz.
SCENARIO_SCHEMA = Schema(
    [
        spec("description", ""),
        spec("kind", "free", choices=SCENARIO_KINDS),
        spec("initial", "equilibrium", choices=INITIAL_STATES),
        spec("duration", 1.0, "s", 1e-3, RUN_S),
        spec(
            "force_at_e",
            [0.0] * 6,
            "N, N m",
            -1e7,
            1e7,
            length=6,
            description="amplitudes [F_X, F_Y, F_Z, M_X, M_Y, M_Z]",
        ),  # fmt: skip
        spec("force_frequency", 1.0, "Hz", 1e-3, 1e4),
    ]
)


def load_scenarios(path: Path) -> dict[str, JointScenario]:
    """The scenarios of a scenarios file, every value within :data:`SCENARIO_SCHEMA`."""
    document = read_yaml(path)
    if not isinstance(document, Mapping) or not document:
        raise ConfigError(f"{path}: expected a mapping of scenario names")
    defaults = SCENARIO_SCHEMA.defaults()
    result = {}
    for name, raw in document.items():
        where = f"{path}: scenario '{name}'"
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{where} must be a mapping")
        missing = [k for k in ("kind", "duration") if k not in raw]
        if missing:
            raise ConfigError(f"{where} lacks {', '.join(repr(k) for k in missing)}")
        values = defaults | SCENARIO_SCHEMA.check(raw, where)
        force = as_floats(values, "force_at_e")
        if len(force) != 6:
            raise ConfigError(
                f"{where}: force_at_e = {force!r}; need 6 numbers "
                "[F_X, F_Y, F_Z, M_X, M_Y, M_Z] (N, N m)"
            )
        result[str(name)] = JointScenario(
            str(name),
            str(values["description"]),
            str(values["kind"]),
            str(values["initial"]),
            as_float(values, "duration"),
            tuple(force),
            as_float(values, "force_frequency"),
        )
    return result


SCENARIOS_FILE = "reflexion_joint_scenarios.yaml"


def scenario_from(values: Mapping[str, ParameterValue]) -> JointScenario:
    path = scenarios_path(values, SCENARIOS_FILE)
    scenarios = load_scenarios(path)
    name = str(values["scenario"])
    if name not in scenarios:
        raise ConfigError(
            f"scenario = {name!r} is not in {path}; valid: {', '.join(sorted(scenarios))}"
        )
    return scenarios[name]


def model_from(values: Mapping[str, ParameterValue]) -> ReflexionJointModel:
    _check_axisymmetric_inertia(values)
    return ReflexionJointModel(
        ReflexionJointParameters(
            **{f.name: as_float(values, f.name) for f in fields(ReflexionJointParameters)}
        )
    )


def _check_axisymmetric_inertia(values: Mapping[str, ParameterValue]) -> None:
    """Principal moments (I_x, I_y, I_y) of a body symmetric about x obey the triangle
    inequality only if I_x <= 2 I_y (I_x = I_y + I_z for a flat disc, the limit). The model
    turns slider and ball together with diag(I_Sx + I_Bx, I_Sy + I_By, I_Sy + I_By).
    The ball alone is not checked: the seed's Table 2 gives I_Bx = 2.17 I_By, so its ball
    is not symmetric about x (I_Bz, which the model takes equal to I_By, is not stated)."""
    slider_x, slider_y = as_float(values, "slider_inertia_x"), as_float(values, "slider_inertia_y")
    ball_x, ball_y = as_float(values, "ball_inertia_x"), as_float(values, "ball_inertia_y")
    for what, axial, transverse in (
        ("slider_inertia_x", slider_x, slider_y),
        ("slider_inertia_x + ball_inertia_x", slider_x + ball_x, slider_y + ball_y),
    ):
        if axial > 2.0 * transverse * (1.0 + 1e-12):
            raise ConfigError(
                f"{what} = {axial:g} kg*m^2 exceeds twice the transverse moment "
                f"({2.0 * transverse:g} kg*m^2): no rigid body symmetric about its axis has "
                "these principal moments (triangle inequality I_x <= I_y + I_z)"
            )


def controller_from(values: Mapping[str, ParameterValue], prefix: str = "") -> YawTestController:
    """The yaw-test controller from its parameters (``prefix`` "yaw_controller." offline)."""

    def f(key: str) -> float:
        return as_float(values, prefix + key)

    limit = f("force_limit")
    return YawTestController(
        YawReference(
            amplitude=f("yaw_amplitude"),
            frequency=f("yaw_frequency"),
            equilibrium_x=f("ball_x_target"),
            slider_target=f("slider_target"),
            arm=f("arm"),
        ),
        PdPositionLaw(
            proportional_gain=f("proportional_gain"),
            derivative_gain=f("derivative_gain"),
            force_limit=limit if limit > 0 else math.inf,
        ),
    )


def period_ns(seconds: float, name: str) -> int:
    """A period in whole nanoseconds (stamps are integers; no drift over long runs)."""
    ns = round(seconds * 1e9)
    if ns < 1 or abs(ns - seconds * 1e9) > 1e-6 * ns:
        raise ConfigError(f"{name} = {seconds!r} s is not a whole number of nanoseconds")
    return int(ns)


def decimation(control_ns: int, rate_hz: float, name: str) -> int:
    """Control periods per output sample; the output period must be a multiple."""
    out_ns = 1e9 / rate_hz
    n = round(out_ns / control_ns)
    if n < 1 or abs(n * control_ns - out_ns) > 1e-6 * out_ns:
        raise ConfigError(
            f"{name} = {rate_hz:g} Hz: its period {out_ns:g} ns is not a whole multiple of "
            f"control_period = {control_ns} ns"
        )
    return int(n)


# -- messages: each topic's columns, encoded offline; the live nodes publish one row's -------


def actuator_state_columns(stamps: StampArray, measured: FloatArray) -> JointStateColumns:
    """/rig/actuator_state of rows (X_E, Z_E, X_E', Z_E')."""
    return JointStateColumns(
        stamps, ACTUATOR_NAMES, measured[:, :2], measured[:, 2:], frame_id=FRAME
    )


def actuator_state_message(ns: int, measured: tuple[float, float, float, float]) -> JointState:
    return _one(actuator_state_columns, ns, measured)


class ActuatorStateMessage:
    """One ``actuator_state_message`` object refilled every control period, for the live
    rig (rclpy serialises a message when it is published, so one object serves every step;
    a new message costs ~5 us, a refill < 1 us, on the lockstep's critical path)."""

    def __init__(self) -> None:
        self.msg = actuator_state_message(0, (0.0, 0.0, 0.0, 0.0))

    def fill(self, ns: int, measured: tuple[float, float, float, float]) -> Any:
        """The message of ``actuator_state_message(ns, measured)``, field for field."""
        t = self.msg.header.stamp
        t.sec, t.nanosec = divmod(int(ns), 1_000_000_000)
        self.msg.position = measured[:2]
        self.msg.velocity = measured[2:]
        return self.msg


def measured_from_message(msg: Any) -> tuple[float, float, float, float]:
    """(X_E, Z_E, X_E', Z_E') from /rig/actuator_state; ValueError names what is wrong."""
    names = tuple(msg.name)
    if names != ACTUATOR_NAMES:
        raise ValueError(f"joint names {names!r}, expected {ACTUATOR_NAMES!r}")
    if len(msg.position) != 2 or len(msg.velocity) != 2:
        raise ValueError(
            f"{len(msg.position)} positions and {len(msg.velocity)} velocities, expected 2 each"
        )
    values = (
        float(msg.position[0]),
        float(msg.position[1]),
        float(msg.velocity[0]),
        float(msg.velocity[1]),
    )
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"non-finite measurement {values!r}")
    return values


def wrench_columns(stamps: StampArray, wrench: FloatArray) -> WrenchColumns:
    """/rig/actuator_wrench of rows [F_X, F_Y, F_Z, M_X, M_Y, M_Z] at E (N, N m)."""
    return WrenchColumns(stamps, FRAME, wrench[:, :3], wrench[:, 3:])


def wrench_message(ns: int, force: Values) -> WrenchStamped:
    """Force [F_X, F_Y, F_Z] and moment [M_X, M_Y, M_Z] at E (N, N m); a missing moment is 0."""
    return _one(wrench_columns, ns, [*(float(v) for v in force), *([0.0] * (6 - len(force)))])


class WrenchMessage:
    """One planar ``wrench_message`` object refilled per command, for the live controller
    (see :class:`ActuatorStateMessage`; a new message costs ~7 us, a refill ~0.5 us)."""

    def __init__(self) -> None:
        self.msg = wrench_message(0, (0.0, 0.0, 0.0))

    def fill(self, ns: int, fx: float, fz: float) -> WrenchStamped:
        """The message of ``wrench_message(ns, (fx, 0.0, fz))``, field for field."""
        t = self.msg.header.stamp
        t.sec, t.nanosec = divmod(int(ns), 1_000_000_000)
        force = self.msg.wrench.force
        force.x, force.z = float(fx), float(fz)
        return self.msg


def command_from_message(msg: Any) -> tuple[float, float]:
    """(F_X, F_Z) from /rig/actuator_wrench; ValueError if not finite or not planar."""
    f, m = msg.wrench.force, msg.wrench.torque
    values = (float(f.x), float(f.z))
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"non-finite command F_X = {values[0]!r}, F_Z = {values[1]!r} N")
    extra = (float(f.y), float(m.x), float(m.y), float(m.z))
    if any(v != 0.0 for v in extra):
        raise ValueError(f"the rig has two actuators (F_X, F_Z); got F_Y, M = {extra!r}")
    return values


def reference_values(ns: int, controller: YawTestController) -> tuple[float, ...]:
    """Desired yaw, X_E, Z_E and their rates at stamp ``ns`` (eqs. 2, 5)."""
    t = ns * 1e-9
    phi, rate = controller.reference.yaw(t)
    x_e, z_e, xd_e, zd_e = controller.reference.point_e(t)
    return phi, x_e, z_e, rate, xd_e, zd_e


def reference_columns(stamps: StampArray, values: FloatArray) -> JointStateColumns:
    """/yaw_test/reference of rows of :func:`reference_values`."""
    return JointStateColumns(stamps, REFERENCE_NAMES, values[:, :3], values[:, 3:])


def reference_message(ns: int, controller: YawTestController) -> JointState:
    return _one(reference_columns, ns, reference_values(ns, controller))


def output_columns(
    stamps: StampArray, position: FloatArray, velocity: FloatArray, constraint: FloatArray
) -> tuple[tuple[str, MessageColumns], ...]:
    """The rig's outputs: joint coordinates and rates, the constraint forces (efforts)."""
    empty = np.zeros((len(stamps), 0))
    return (
        (JOINT_TOPIC, JointStateColumns(stamps, JOINT_NAMES, position, velocity)),
        (CONSTRAINT_TOPIC, JointStateColumns(stamps, CONSTRAINT_NAMES, empty, empty, constraint)),
    )


def rig_messages(ns: int, out: RigOutputs) -> list[tuple[str, Any]]:
    """The live rig's outputs at ``ns``: message 0 of :func:`output_columns` of one row."""
    return row_messages(output_columns, ns, out.position, out.velocity, out.constraint)


def _one(columns: Callable[[StampArray, FloatArray], MessageColumns], ns: int, row: Values) -> Any:
    """The message of one row through a topic's columns (the live nodes' messages)."""
    return columns(np.array([ns], dtype=np.int64), np.array([row], dtype=np.float64)).message(0)


def shortest_run(values: Mapping[str, ParameterValue], kind: str) -> ShortestRun:
    """The yaw test steps control periods; a free or forced run outputs samples."""
    if kind == "yaw_test":
        period = as_float(values, "control_period")
        return two_samples(period, f"control_period = {period:g} s")
    rate = as_float(values, "output_rate")
    return two_samples(round(1e9 / rate) * 1e-9, f"output_rate = {rate:g} Hz")


class ReflexionJointTwin:
    """One configured pipe-joint twin: model, scenario, rig and controller settings."""

    def __init__(self, values: Mapping[str, ParameterValue]) -> None:
        self.values = dict(values)
        self.scenario = scenario_from(self.values)
        self.model = model_from(self.values)
        self.control_ns = period_ns(as_float(self.values, "control_period"), "control_period")
        self.joint_decimation = decimation(
            self.control_ns, as_float(self.values, "joint_state_rate"), "joint_state_rate"
        )
        shortest = shortest_run(self.values, self.scenario.kind)
        check_duration(SystemName.REFLEXION_JOINT, self.values, shortest)
        given = as_float(self.values, "duration")
        self.duration = given if given > 0 else self.scenario.duration
        self.steps = int(round(self.duration * 1e9 / self.control_ns))
        self.position_noise = as_float(self.values, "position_noise")
        if self.position_noise > 0.0 and noise_seed(self.values) == NO_NOISE:
            raise ConfigError(
                f"position_noise = {self.position_noise:g} needs a noise_seed >= 0 "
                "(simulate --noise-seed N); position_noise = 0 publishes no noise"
            )
        self.noise = run_noise(self.values)  # drawn on in output order

    def measured_position(self, position: FloatArray) -> FloatArray:
        """The published joint positions (rows of outputs): with ``position_noise``."""
        if self.noise is None:
            return position
        return self.noise.positions(JOINT_TOPIC, position, self.position_noise)

    def measured_outputs(self, out: RigOutputs) -> RigOutputs:
        """What the live rig publishes of one output: :meth:`measured_position` of its row."""
        if self.noise is None or self.position_noise == 0.0:
            return out
        row = self.measured_position(np.array([out.position], dtype=np.float64))[0]
        return replace(out, position=tuple(float(v) for v in row))

    def initial_state(self) -> FloatArray:
        """14 values [x, x'] of the scenario's start."""
        state = np.zeros(2 * N_DOF)
        if self.scenario.initial == "equilibrium":
            state[:N_DOF] = self.model.equilibrium()
        else:
            state[3] = self.model.parameters.d
        return state

    def rig(self) -> RigSimulation:
        """The rig at the scenario's start, held at Y = Z = theta = psi = 0."""
        start = self.initial_state()
        initial: RigState = (float(start[0]), float(start[3]), float(start[4]), 0.0, 0.0, 0.0)
        return RigSimulation(
            self.model,
            self.control_ns * 1e-9,
            int(as_float(self.values, "substeps")),
            initial,
        )

    def stamp_ns(self, k: int) -> int:
        return k * self.control_ns

    def config_text(self, controller: Mapping[str, ParameterValue] | None = None) -> str:
        extra = {} if controller is None else {"controller": dict(controller)}
        return config_text(
            SystemName.REFLEXION_JOINT, self.scenario.name, self.values,
            scenario_kind=self.scenario.kind, **extra,
        )  # fmt: skip


def held_run(twin: ReflexionJointTwin) -> HeldRun | None:
    """What a free or forced run holds at its peak (:mod:`vib_twin.resources`), per
    output sample (:func:`free_segments`): the output times and their differences (checked
    to be uniform), the integrator's state (14), the stamps; a forced run also its force as
    an ndarray of 6 per sample (its object, about 128 bytes, and its data: 22 values) and
    the list of them (1), then stacked (6). None for the yaw test: it streams."""
    kind = twin.scenario.kind
    if kind == "yaw_test":
        return None
    rate = as_float(twin.values, "output_rate")
    period = round(1e9 / rate) * 1e-9  # as free_segments steps
    floats = 1 + 1 + 2 * N_DOF + 1 + (22 + 1 + 6 if kind == "forced" else 0)
    whole = as_float(twin.values, "duration") <= 0.0
    return HeldRun(twin.duration, 1 / period, floats, f"output_rate = {rate:g} Hz", whole)


def free_segments(twin: ReflexionJointTwin, segment_s: float | None) -> Iterator[Segment]:
    """The unconstrained 7-DOF joint (free or forced) by the model's compiled DOP853, whole
    (here, before the first segment: bad input fails before a bag exists), then encoded a
    segment at a time: the joint coordinates every output period, and the applied force."""
    scenario = twin.scenario
    out_ns = round(1e9 / as_float(twin.values, "output_rate"))
    n = int(round(twin.duration * 1e9 / out_ns))
    times = np.arange(n + 1, dtype=np.float64) * (out_ns * 1e-9)
    force = None
    if scenario.kind == "forced":
        force = HarmonicForce(scenario.force_at_e, scenario.force_frequency)
    result = twin.model.simulate((0.0, times[-1]), twin.initial_state(), force, t_eval=times)
    stamps = np.arange(n + 1, dtype=np.int64) * out_ns
    topics: list[tuple[str, MessageColumns]] = [
        (
            JOINT_TOPIC,
            JointStateColumns(
                stamps,
                JOINT_NAMES,
                twin.measured_position(result.state[:, :N_DOF]),
                result.state[:, N_DOF:],
            ),
        )
    ]
    if force is not None:
        topics.append(
            (ACTUATOR_WRENCH_TOPIC, wrench_columns(stamps, np.array([force(t) for t in times])))
        )
    return column_segments(topics, segment_s, out_ns * 1e-9)


# The yaw test a segment at a time: the durability run of any length. The closed loop keeps
# each segment's numbers in columns and encodes them a topic at a time (vib_twin.bag.encode).
# Everything the loop carries from one control period to the next (the rig's integrator state,
# the step index, the last reference sample) lives in YawTestLoop across segments, so the
# messages do not depend on where the run is cut (tested bit for bit against one segment).
# Memory: one segment whatever the run's duration.
@dataclass(frozen=True)
class YawColumns:
    """Consecutive control periods of the closed loop, stamped ``stamp_ns``, as columns."""

    stamp_ns: StampArray  # every control period
    measured: FloatArray  # (n, 4): X_E, Z_E, X_E', Z_E' (m, m/s)
    command: FloatArray  # (n, 2): F_X, F_Z (N)
    reference_ns: StampArray
    reference: FloatArray  # (m, 6): yaw, X_E, Z_E desired, then their rates
    output_ns: StampArray
    position: FloatArray  # (p, 7) the joint coordinates, held ones exactly zero
    velocity: FloatArray  # (p, 7)
    constraint: FloatArray  # (p, 4) ball_y, ball_z (N), pitch, roll (N m)

    def segment(self) -> Segment:
        """The messages, in the live run's topic order, as CDR rows."""
        fast, n = self.stamp_ns, len(self.stamp_ns)
        wrench = np.zeros((n, 6))
        wrench[:, 0], wrench[:, 2] = self.command[:, 0], self.command[:, 1]
        topics: tuple[tuple[str, MessageColumns], ...] = (
            (CLOCK_TOPIC, ClockColumns(fast)),
            (ACTUATOR_STATE_TOPIC, actuator_state_columns(fast, self.measured)),
            (ACTUATOR_WRENCH_TOPIC, wrench_columns(fast, wrench)),
            (REFERENCE_TOPIC, reference_columns(self.reference_ns, self.reference)),
            *output_columns(self.output_ns, self.position, self.velocity, self.constraint),
        )
        return Segment(encoded(topics), n)


class YawTestLoop:
    """The lockstep yaw test's closed loop, run a segment at a time: at control period k the
    state is measured, the PD command computed from it at t_k, the reference sampled when a
    new reference period begins, the joint coordinates and constraint forces output every
    ``joint_decimation`` periods, and the rig integrated to t_k+1 holding the command."""

    def __init__(
        self, twin: ReflexionJointTwin, controller: YawTestController, reference_rate: float
    ) -> None:
        self.twin = twin
        self.controller = controller
        self.rig = twin.rig()
        self.reference_ns = round(1e9 / reference_rate)
        self.last_reference = -1
        self.step = 0  # the next control period

    @property
    def done(self) -> bool:
        return self.step > self.twin.steps

    def run(self, stop: int) -> YawColumns:
        """Control periods ``step`` .. ``stop - 1`` (at most to the end of the run)."""
        twin, rig, command = self.twin, self.rig, self.controller.command
        first, stop = self.step, min(stop, twin.steps + 1)
        control_ns, last_step, every = twin.control_ns, twin.steps, twin.joint_decimation
        reference_ns, last_reference = self.reference_ns, self.last_reference
        measured_rows: list[tuple[float, float, float, float]] = []
        commands: list[tuple[float, float]] = []
        reference_stamps: list[int] = []
        references: list[tuple[float, ...]] = []
        output_stamps: list[int] = []
        positions: list[tuple[float, ...]] = []
        velocities: list[tuple[float, ...]] = []
        constraints: list[tuple[float, float, float, float]] = []
        for k in range(first, stop):
            ns = k * control_ns
            measured = rig.actuator_state()
            fx, fz = command(ns * 1e-9, measured)
            measured_rows.append(measured)
            commands.append((fx, fz))
            if ns // reference_ns != last_reference:
                last_reference = ns // reference_ns
                reference_stamps.append(ns)
                references.append(reference_values(ns, self.controller))
            if k % every == 0:
                out = rig.outputs(fx, fz)
                output_stamps.append(ns)
                positions.append(out.position)
                velocities.append(out.velocity)
                constraints.append(out.constraint)
            if k < last_step:
                rig.advance(fx, fz)
        self.step, self.last_reference = stop, last_reference
        return YawColumns(
            np.arange(first, stop, dtype=np.int64) * control_ns,
            _table(measured_rows, 4),
            _table(commands, 2),
            np.array(reference_stamps, dtype=np.int64),
            _table(references, 6),
            np.array(output_stamps, dtype=np.int64),
            twin.measured_position(_table(positions, 7)),
            _table(velocities, 7),
            _table(constraints, 4),
        )


def _table(rows: Sequence[tuple[float, ...]], width: int) -> FloatArray:
    table: FloatArray = np.array(rows, dtype=np.float64).reshape(len(rows), width)
    return table


def yaw_test_segments(loop: YawTestLoop, segment_steps: int) -> Iterator[Segment]:
    """The whole run, ``segment_steps`` control periods per segment."""
    while not loop.done:
        try:
            segment = loop.run(loop.step + segment_steps).segment()
        except ModelError:  # the controller refuses a non-finite state: say why it is
            why = loop.rig.diverged(math.inf, math.inf)
            if not why:
                raise
            t = loop.rig.step_index * loop.twin.control_ns * 1e-9
            raise ModelError(f"the rig diverged by t = {t:.6g} s: {why}") from None
        yield segment


class ReflexionJointSystem:
    """Registry entry of the pipe-joint twin."""

    name = SystemName.REFLEXION_JOINT
    node_name = "joint_rig_sim"
    params_file = "reflexion_joint.yaml"
    companion_nodes: tuple[str, ...] = (CONTROLLER_NODE,)
    schema = SCHEMA
    file_schemas: Mapping[str, Schema] = {"a scenario of scenarios_file": SCENARIO_SCHEMA}

    def scenario_names(self, values: Mapping[str, ParameterValue]) -> list[str]:
        return sorted(load_scenarios(scenarios_path(values, SCENARIOS_FILE)))

    def modes(self, values: Mapping[str, ParameterValue]) -> list[Mode]:
        """Small motion about the static equilibrium, the slider off the stop (seed §4)."""
        return model_from(values).modes()

    def reference_modes(self) -> list[ReferenceMode]:
        source = "seed 002 section 4, free response (Fig. 7)"
        return [
            ReferenceMode("coupled vertical/pitch", "ball_pitch", 3.8, source),
            ReferenceMode("ball X on the seals", "ball_x", 975.0, source),
        ]

    def shortest_run(self, values: Mapping[str, ParameterValue]) -> ShortestRun:
        return shortest_run(values, scenario_from(values).kind)

    def topics(self) -> list[TopicSpec]:
        return [
            TopicSpec(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", SENSOR_QOS),
            TopicSpec(ACTUATOR_STATE_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(ACTUATOR_WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", SENSOR_QOS),
            TopicSpec(JOINT_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(CONSTRAINT_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(REFERENCE_TOPIC, "sensor_msgs/msg/JointState", SENSOR_QOS),
            TopicSpec(CONFIG_TOPIC, "std_msgs/msg/String", LATCHED_QOS),
        ]

    def run(self, values: Mapping[str, ParameterValue], segment_s: float | None = None) -> Run:
        """Free and forced runs: the compiled DOP853 over the whole run, then its outputs a
        segment at a time. The yaw test: the lockstep closed loop of the live rig and
        controller, run a segment of ``segment_s`` simulated seconds at a time, so any
        duration takes the memory of one segment."""
        twin = ReflexionJointTwin(values)
        if twin.scenario.kind != "yaw_test":
            check_fits(self.name.value, held_run(twin))  # before it allocates
            config = one_message(CONFIG_TOPIC, 0, config_message(twin.config_text()))
            return Run((config,), free_segments(twin, segment_s))
        prefix = f"{CONTROLLER_NODE}."  # the yaw test's config names the controller's keys too
        keys = {k.removeprefix(prefix): v for k, v in values.items() if k.startswith(prefix)}
        config = one_message(CONFIG_TOPIC, 0, config_message(twin.config_text(keys)))
        controller = controller_from(values, prefix)
        loop = YawTestLoop(twin, controller, as_float(values, prefix + "reference_rate"))
        steps = segment_steps(segment_s, twin.control_ns * 1e-9)
        return Run((config,), yaw_test_segments(loop, steps), twin.duration)

    def held_run(
        self, values: Mapping[str, ParameterValue], messages: bool = True
    ) -> HeldRun | None:
        return held_run(ReflexionJointTwin(values))

    def sweep_spec(self, parameter: str) -> ParameterSpec:
        raise ConfigError(
            "reflexion_joint has no design sweep yet; run scenarios with --set instead"
        )

    def sweep(
        self, values: Mapping[str, ParameterValue], parameter: str, points: Sequence[float]
    ) -> list[SweepPoint]:
        self.sweep_spec(parameter)  # refuses: the joint has no sweep
        return []

    def analyze(self, bag: Bag, **options: float) -> dict[str, Any]:
        from vib_twin.analysis.reflexion_joint import DEFAULT_BASQUIN_EXPONENT, analyze_bag

        unknown = set(options) - {"basquin_exponent"}
        if unknown:
            raise ConfigError(f"analysis options {sorted(unknown)}: valid: basquin_exponent")
        if options and REFERENCE_TOPIC not in bag.topics:  # said, not ignored
            raise ConfigError(
                f"--basquin-exponent applies to yaw-test bags; bag {bag.path} has no "
                f"{REFERENCE_TOPIC} (a free or forced run)"
            )
        return analyze_bag(bag, options.get("basquin_exponent", DEFAULT_BASQUIN_EXPONENT))

    def summary(self, result: dict[str, Any]) -> str:
        from vib_twin.analysis.reflexion_joint import summary

        return summary(result)

    def report(self, bag: Bag, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> TwinReport:
        from vib_twin.analysis.reflexion_joint_report import report

        return report(bag, result, rows)
