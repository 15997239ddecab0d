"""Every twin's offline run (``TwinSystem.run``): one shape, the live nodes' messages.

A run is its latched messages, then segments of encoded rows per topic. The rows must not
depend on where the run is cut into segments, must be the messages the live nodes build for
the same state (they go through the same column builders), and bad input must fail when the
run is made, before a bag writer sees a segment.
"""

from __future__ import annotations

import array
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import assert_same_numbers
from rclpy.serialization import deserialize_message

from vib_twin.errors import VibTwinError
from vib_twin.models.joint_rig import RigOutputs
from vib_twin.models.reflexion_joint import HarmonicForce
from vib_twin.ros_interface import message_class
from vib_twin.runs import Run
from vib_twin.systems import get_system, load_values
from vib_twin.systems.cab_seat import CabSeatTwin
from vib_twin.systems.isolation_table import IsolationTableTwin
from vib_twin.systems.reflexion_joint import (
    ACTUATOR_WRENCH_TOPIC,
    CONSTRAINT_TOPIC,
    JOINT_TOPIC,
    ReflexionJointTwin,
    rig_messages,
)

EPS = float(np.finfo(np.float64).eps)
RUNS = [
    ("cab_seat", {"scenario": "flat_6kmh", "duration": 0.4}),
    ("isolation_table", {"scenario": "single_mass_sine", "duration": 0.4}),
    ("reflexion_joint", {"scenario": "forced_fx", "duration": 0.03}),
    ("reflexion_joint", {"scenario": "free_response", "duration": 0.03}),
    ("reflexion_joint", {"scenario": "yaw_test", "duration": 0.03}),
]


def _values(system: str, extra: dict[str, Any]) -> dict[str, Any]:
    return dict(load_values(get_system(system), None, extra))


def _rows(run: Run) -> dict[str, tuple[list[int], bytes, int]]:
    """Per sampled topic: every stamp, the CDR of every message back to back, the
    segments' steps. (The leading messages are left out: rclpy's serialize_message leaves
    their CDR alignment padding uninitialised, so their bytes differ from run to run.)"""
    out: dict[str, tuple[list[int], bytes, int]] = {}
    steps = 0
    for segment in run.segments:
        steps += segment.steps
        for batch in segment.batches:
            stamps, raw, _ = out.get(batch.topic, ([], b"", 0))
            out[batch.topic] = (stamps + batch.stamp_ns.tolist(), raw + batch.raw.tobytes(), 0)
    return {topic: (stamps, raw, steps) for topic, (stamps, raw, _) in out.items()}


def _decoded(run: Run, msgtypes: dict[str, str]) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}
    for segment in run.segments:
        for batch in segment.batches:
            cls = message_class(msgtypes[batch.topic])
            out.setdefault(batch.topic, []).extend(
                (ns, deserialize_message(raw, cls))
                for ns, raw in zip(batch.stamp_ns.tolist(), batch.datas(), strict=True)
            )
    return out


def _numbers(msg: Any) -> tuple[list[Any], list[float]]:
    """A message's stamps, names and frames (compared exactly) and its float fields."""
    exact: list[Any] = []
    floats: list[float] = []

    def walk(value: Any) -> None:
        if isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, list):
            for v in value:
                walk(v)
        elif isinstance(value, float):
            floats.append(value)
        else:
            exact.append(value)

    walk(message_to_dict(msg))
    return exact, floats


def assert_same_message(got: Any, want: Any, what: str) -> None:
    """The same stamps, names and frames; the numbers to the rounding of the few elementwise
    operations (sin, cos, products) between the state and a field, done on a row or on a
    column."""
    got_exact, got_floats = _numbers(got)
    want_exact, want_floats = _numbers(want)
    assert got_exact == want_exact, what
    if want_floats:
        assert_same_numbers(got_floats, want_floats, what, rounding=8 * EPS)


@pytest.mark.parametrize(("system", "extra"), RUNS, ids=[e["scenario"] for _, e in RUNS])
def test_a_run_does_not_depend_on_its_segments(system: str, extra: dict[str, Any]) -> None:
    twin = get_system(system)
    values = _values(system, extra)
    whole_run, cut_run = twin.run(values, 10.0), twin.run(values, 0.0073)  # 0.0073: no period
    msgtypes = {t.name: t.msgtype for t in twin.topics()}
    for a, b in zip(whole_run.leading, cut_run.leading, strict=True):
        cls = message_class(msgtypes[a.topic])
        assert a.topic == b.topic and a.stamp_ns.tolist() == b.stamp_ns.tolist() == [0]
        assert deserialize_message(a.datas()[0], cls) == deserialize_message(b.datas()[0], cls)
    whole, cut = _rows(whole_run), _rows(cut_run)
    assert whole == cut
    steps = {s for _, _, s in whole.values()}
    assert len(steps) == 1 and steps.pop() > 0
    for topic, (stamps, _, _) in whole.items():
        assert stamps == sorted(stamps), topic


def test_cab_live_messages_are_the_runs_rows() -> None:
    """cab_seat_sim (scenario or mount IMUs) builds sample k from the stepped state as the
    offline run encodes it."""
    system = get_system("cab_seat")
    values = _values("cab_seat", {"scenario": "bumps_one_side_4p4kmh", "duration": 3.0})
    twin = CabSeatTwin(values)
    motion, response = twin.simulate()
    msgtypes = {t.name: t.msgtype for t in system.topics()}
    offline = _decoded(system.run(values), msgtypes)
    for k in range(0, motion.time.size, 97):
        live = twin.live_messages(
            k,
            response.position[k],
            response.velocity[k],
            response.acceleration[k],
            motion.displacement[k],
            motion.velocity[k],
        )
        assert [t for t, _ in live] == list(offline)  # the order the node publishes
        for topic, msg in live:
            ns, want = offline[topic][k]
            assert ns == twin.stamp_ns(k)
            assert_same_message(msg, want, f"{topic} sample {k}")


def test_table_live_messages_are_the_runs_rows() -> None:
    system = get_system("isolation_table")
    values = _values("isolation_table", {"scenario": "lcd_inspection_diagonal", "duration": 3.0})
    twin = IsolationTableTwin(values)
    sim = twin.simulation(twin.planned_trajectory())
    msgtypes = {t.name: t.msgtype for t in system.topics()}
    offline = _decoded(system.run(values), msgtypes)
    for k in range(sim.steps + 1):  # stepped as the live node steps it
        if k > 0:
            sim.advance()
        if k % 89:
            continue
        for topic, msg in twin.live_messages(k, *sim.outputs()):
            ns, want = offline[topic][k]
            assert ns == twin.stamp_ns(k)
            assert_same_message(msg, want, f"{topic} sample {k}")


def test_rig_outputs_are_the_yaw_runs_rows() -> None:
    """joint_rig_sim's joint coordinates and constraint forces: the same fields (names,
    frame, which arrays are empty) as the offline yaw test's rows."""
    system = get_system("reflexion_joint")
    values = _values("reflexion_joint", {"scenario": "yaw_test", "duration": 0.02})
    msgtypes = {t.name: t.msgtype for t in system.topics()}
    offline = _decoded(system.run(values), msgtypes)
    joints, constraints = offline[JOINT_TOPIC], offline[CONSTRAINT_TOPIC]
    assert [ns for ns, _ in joints] == [ns for ns, _ in constraints]
    for (ns, joint), (_, constraint) in zip(joints, constraints, strict=True):
        outputs = RigOutputs(tuple(joint.position), tuple(joint.velocity), tuple(constraint.effort))
        live = dict(rig_messages(ns, outputs))
        assert live[JOINT_TOPIC] == joint and live[CONSTRAINT_TOPIC] == constraint


def test_forced_run_carries_the_applied_force_and_the_integrated_state() -> None:
    system = get_system("reflexion_joint")
    values = _values("reflexion_joint", {"scenario": "forced_fz", "duration": 0.02})
    twin = ReflexionJointTwin(values)
    msgtypes = {t.name: t.msgtype for t in system.topics()}
    offline = _decoded(system.run(values), msgtypes)
    stamps = np.array([ns for ns, _ in offline[JOINT_TOPIC]])
    assert stamps[0] == 0 and np.all(np.diff(stamps) == stamps[1])  # every output period
    times = np.arange(stamps.size) * (int(stamps[1]) * 1e-9)
    force = HarmonicForce(twin.scenario.force_at_e, twin.scenario.force_frequency)
    wrenches = offline[ACTUATOR_WRENCH_TOPIC]
    assert [ns for ns, _ in wrenches] == stamps.tolist()
    for t, (_, msg) in zip(times, wrenches, strict=True):
        f, m = msg.wrench.force, msg.wrench.torque
        assert [f.x, f.y, f.z, m.x, m.y, m.z] == force(t).tolist()
        assert msg.header.frame_id == "housing"
    result = twin.model.simulate((0.0, times[-1]), twin.initial_state(), force, t_eval=times)
    position = np.array([msg.position for _, msg in offline[JOINT_TOPIC]])
    np.testing.assert_array_equal(position, result.state[:, :7])


def test_bad_input_fails_when_the_run_is_made(tmp_path: Path) -> None:
    """The base motion is read and the model run before ``run`` returns: a record with a
    bad value fails there, before any segment reaches a writer."""
    csv = tmp_path / "bad.csv"
    csv.write_text("t,q1,q2,q3,q4\n0,0,0,0,0\n0.001,0,abc,0,0\n")
    values = _values("cab_seat", {"excitation_file": str(csv)})
    with pytest.raises(VibTwinError, match="line 3"):
        get_system("cab_seat").run(values)


def message_to_dict(msg: Any) -> Any:
    """An rclpy message as plain Python data."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {
            name: message_to_dict(getattr(msg, name)) for name in msg.get_fields_and_field_types()
        }
    if isinstance(msg, np.ndarray):
        return [message_to_dict(v) for v in msg.tolist()]
    if isinstance(msg, list | tuple | array.array):
        return [message_to_dict(v) for v in msg]
    if isinstance(msg, np.generic):
        return msg.item()
    return msg
