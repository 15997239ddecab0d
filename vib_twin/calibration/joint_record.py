"""The pipe joint's measured record for the time-history fit: a free (or harmonically forced)
response on /rig/joint_states, predicted by the compiled model (models/reflexion_compiled.py).

The run starts where the scenario starts (``neutral``: x_G = d, all else at rest;
``equilibrium``: the static equilibrium of the parameters being predicted) at the bag's first
joint-state stamp; a forced scenario adds its harmonic force at E (and a recorded
/rig/actuator_wrench must be that force: the compiled model is driven by the scenario's). The
outputs are the joint positions the response moves: ball_z, yaw and roll stay exactly zero in
the symmetric free response whatever the seal parameters, so they carry only sensor noise and
are left out.

The window is short: at most :data:`WINDOW_S` (50 periods of the ~1 kHz ball-X mode, 1.6
decay time constants at the paper's loss factor 0.01), ending before the slider's first
contact with its end stop as predicted at the starting parameters (from the first impact on,
~0.096 s into the paper's free response, the runs are chaotic and compare by statistics only).
One prediction of 0.05 s costs ~6 ms (500 samples, ~1000 DOP853 steps): a fit of the seal
modulus and loss factor, ~200 model runs, ~1.5 s. Whitened per channel (time_fit), the fit
finds the hidden seal modulus from a start 15 % off (7 % in frequency, over three cycles of drift
over the window), so no continuation over growing windows is needed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vib_twin.bag.errors import BagError
from vib_twin.calibration.records import require_topics, uniform_step
from vib_twin.config import ParameterValue
from vib_twin.errors import ConfigError
from vib_twin.models.linear import FloatArray
from vib_twin.models.reflexion_joint import N_DOF, HarmonicForce
from vib_twin.systems.reflexion_joint import (
    ACTUATOR_WRENCH_TOPIC,
    JOINT_NAMES,
    JOINT_TOPIC,
    JointScenario,
    model_from,
    scenario_from,
)

if TYPE_CHECKING:
    from vib_twin.bag.reader import Bag
    from vib_twin.models.reflexion_compiled import SimulationResult

WINDOW_S = 0.05  # s of record fitted (at most)
CONTACT_MARGIN = 0.8  # the window ends by this share of the time to the first stop contact
MIN_SAMPLES = 20
STRUCTURAL_ZERO = 1e-12  # m or rad: a joint the predicted response does not move
FORCE_TOLERANCE = 1e-6  # of the amplitude: a recorded wrench is the scenario's force
NEEDED = {JOINT_TOPIC: "the joint positions, sensor_msgs/JointState: output"}


@dataclass(frozen=True)
class JointRecord:
    """:class:`vib_twin.calibration.records.RecordModel` of a reflexion_joint free or forced
    run (:func:`read_joint_record`)."""

    scenario: JointScenario
    force: HarmonicForce | None
    time: FloatArray  # (N,) s from the first sample
    columns: tuple[int, ...]  # the joints (indices of JOINT_NAMES) measured and moved
    measured: FloatArray  # (N, len(columns)) their positions (m, rad)

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(f"{JOINT_TOPIC} position.{JOINT_NAMES[j]}" for j in self.columns)

    def predict(self, values: Mapping[str, ParameterValue]) -> np.ndarray:
        """The joint positions of the measured channels at the measured samples."""
        run = _run(self.scenario, self.force, values, self.time)
        return np.ascontiguousarray(run.state[:, list(self.columns)])


def read_joint_record(
    bag: Bag, values: Mapping[str, ParameterValue], window_s: float = WINDOW_S
) -> JointRecord:
    """The record of ``bag`` predicted from the parameter set ``values`` in the scenario the
    bag recorded (:func:`_run_settings`), at most ``window_s`` from its first sample.
    BagError for a bag without the joint positions, not uniformly stamped, or with a
    recorded force that is not the scenario's; ConfigError for a yaw-test scenario or a
    record too short before the first stop contact."""
    where = f"bag {bag.path}"
    scenario = scenario_from(_run_settings(bag, values))
    if scenario.kind == "yaw_test":
        raise ConfigError(
            f"{where}: scenario {scenario.name!r} is the closed-loop yaw test; calibrate "
            "reflexion_joint from a free or forced run (e.g. --set scenario=free_response)"
        )
    force = None
    if scenario.kind == "forced":
        force = HarmonicForce(scenario.force_at_e, scenario.force_frequency)
    require_topics(bag, NEEDED, "reflexion_joint")
    series = bag.joint_states(JOINT_TOPIC)
    dt = uniform_step(series.stamp_ns, JOINT_TOPIC, bag)
    time = np.arange(series.stamp_ns.size, dtype=np.float64) * dt
    n = min(time.size, int(math.floor(window_s / dt + 1e-9)) + 1)
    start = _run(scenario, force, values, time[:n])
    if start.contact_switches and start.switch_log is not None:
        first = float(start.switch_log[0, 0])
        n = min(n, int(math.floor(CONTACT_MARGIN * first / dt)) + 1)
        start = _run(scenario, force, values, time[:n])
    if n < MIN_SAMPLES:
        raise ConfigError(
            f"{where}: {n} samples of {JOINT_TOPIC} before the slider's first stop contact "
            f"(predicted at {time[n - 1] / CONTACT_MARGIN:.3g} s); a fit needs at least "
            f"{MIN_SAMPLES}"
        )
    if force is not None and bag.topics.get(ACTUATOR_WRENCH_TOPIC, ("", 0))[1]:
        _check_force(bag, force, int(series.stamp_ns[0]))
    moved = np.ptp(start.state[:, :N_DOF], axis=0) > STRUCTURAL_ZERO
    columns = tuple(j for j in range(N_DOF) if moved[j] and JOINT_NAMES[j] in series.names)
    if not columns:
        raise BagError(
            f"{where}: {JOINT_TOPIC} names {list(series.names)}, none of the joints the run "
            f"moves ({', '.join(JOINT_NAMES[j] for j in np.flatnonzero(moved))})"
        )
    picked = [series.names.index(JOINT_NAMES[j]) for j in columns]
    measured = np.ascontiguousarray(series.position[:n, picked], dtype=np.float64)
    return JointRecord(scenario, force, time[:n], columns, measured)


def _run_settings(bag: Bag, values: Mapping[str, ParameterValue]) -> dict[str, ParameterValue]:
    """``values`` with the scenario the bag's /vib_twin/config recorded (name and scenarios
    file; none of its physical parameters, the hidden truth of a synthetic bag); a field bag
    without config runs the scenario of ``values`` (``--set scenario=...``)."""
    recorded = bag.config or {}
    settings = dict(values)
    parameters = recorded.get("parameters")
    if isinstance(recorded.get("scenario"), str):
        settings["scenario"] = recorded["scenario"]
        if isinstance(parameters, Mapping) and isinstance(parameters.get("scenarios_file"), str):
            settings["scenarios_file"] = parameters["scenarios_file"]
    return settings


def _run(
    scenario: JointScenario,
    force: HarmonicForce | None,
    values: Mapping[str, ParameterValue],
    time: FloatArray,
) -> SimulationResult:
    model = model_from(values)
    state = np.zeros(2 * N_DOF)
    if scenario.initial == "equilibrium":
        state[:N_DOF] = model.equilibrium()
    else:
        state[3] = model.parameters.d
    return model.simulate((0.0, float(time[-1])), state, force, t_eval=time)


def _check_force(bag: Bag, force: HarmonicForce, t0_ns: int) -> None:
    stamps, rows = [], []
    for _, msg in bag.messages(ACTUATOR_WRENCH_TOPIC):
        stamp = msg.header.stamp
        stamps.append(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
        f, m = msg.wrench.force, msg.wrench.torque
        rows.append((f.x, f.y, f.z, m.x, m.y, m.z))
    recorded = np.array(rows, dtype=np.float64).reshape(-1, 6)
    expected = np.array([force((s - t0_ns) * 1e-9) for s in stamps]).reshape(-1, 6)
    scale = float(np.max(np.abs(force.amplitude)))
    if not np.allclose(recorded, expected, rtol=0.0, atol=FORCE_TOLERANCE * scale):
        raise BagError(
            f"bag {bag.path}: {ACTUATOR_WRENCH_TOPIC} is not the scenario's harmonic force "
            f"({_force_text(force)}); the compiled model is driven by the scenario's"
        )


def _force_text(force: HarmonicForce) -> str:
    amplitude = ", ".join(f"{v:g}" for v in force.amplitude)
    return f"[{amplitude}] sin(2 pi {force.frequency_hz:g} t)"
