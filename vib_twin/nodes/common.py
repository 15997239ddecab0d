"""What every vib_twin node shares: start-up, clean stop on signals, parameters."""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any, Protocol

import rclpy
import rclpy.utilities
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from vib_twin.config import ParameterValue, Schema
from vib_twin.errors import VibTwinError


class StopFlag:
    """Set by SIGINT/SIGTERM; loops poll it so nodes stop within their spin timeout.

    rclpy's own handlers are not installed: they shut the context down under our feet,
    and we need to finish the bag or the publish queue first.
    """

    def __init__(self) -> None:
        self.requested = False
        self.signal_name = ""
        signal.signal(signal.SIGINT, self._handle)
        signal.signal(signal.SIGTERM, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True
        self.signal_name = signal.Signals(signum).name


def log(node: Node) -> Any:
    """The node's rcutils logger (rclpy leaves ``get_logger`` unannotated)."""
    return Node.get_logger(node)


def init_ros(args: Sequence[str] | None) -> None:
    rclpy.init(
        args=list(args) if args is not None else None,
        signal_handler_options=SignalHandlerOptions.NO,
    )


def make_executor(node: Node) -> SingleThreadedExecutor:
    """One executor for the node's life (``rclpy.spin_once`` builds a new one per call)."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    return executor


class DirectSubscription:
    """One subscription read without executor turns, for lockstep loops.

    An executor turn rebuilds a wait set over every entity of the node (parameter services,
    QoS events: ~0.35 ms measured), which would bound a lockstep loop at ~1 kHz. Waiting on
    a wait set of this one subscription and taking from its handle (what the executor does
    inside) costs a few microseconds. Spin the executor now and then for the services.
    """

    def __init__(self, node: Node, subscription: Any) -> None:
        self.subscription = subscription
        self.wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)

    def take(self) -> Any:
        """The next queued message, or None."""
        sub = self.subscription
        with sub.handle:
            item = sub.handle.take_message(sub.msg_type, False)
        return None if item is None else item[0]

    def wait(self, timeout_s: float) -> None:
        """Block until a message is queued or ``timeout_s`` passed."""
        sub = self.subscription
        with sub.handle:
            self.wait_set.clear_entities()
            self.wait_set.add_subscription(sub.handle)
            self.wait_set.wait(max(0, int(timeout_s * 1e9)))


class DirectSubscriptions:
    """Several subscriptions read without executor turns (see :class:`DirectSubscription`)."""

    def __init__(self, node: Node, subscriptions: list[Any]) -> None:
        self.subscriptions = subscriptions
        self.wait_set = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, node.context.handle)

    def take_all(self) -> list[tuple[int, Any]]:
        """Every queued message as (subscription index, message), topic by topic."""
        out: list[tuple[int, Any]] = []
        for i, sub in enumerate(self.subscriptions):
            while True:
                with sub.handle:
                    item = sub.handle.take_message(sub.msg_type, False)
                if item is None:
                    break
                out.append((i, item[0]))
        return out

    def wait(self, timeout_s: float) -> None:
        self.wait_set.clear_entities()
        for sub in self.subscriptions:
            with sub.handle:
                self.wait_set.add_subscription(sub.handle)
        self.wait_set.wait(max(0, int(timeout_s * 1e9)))


def declare_schema(node: Node, schema: Schema) -> dict[str, ParameterValue]:
    """Declare every schema key as a parameter and return the validated values.

    Dynamic typing lets ``-p rate_hz:=500`` (an integer) set a double parameter; the schema
    then checks type and range with the same message as the ``vib-twin`` command.
    """
    raw: dict[str, Any] = {}
    for spec in schema.specs.values():
        descriptor = ParameterDescriptor(
            description=f"{spec.description} [{spec.valid_range()}]".strip(),
            dynamic_typing=True,
        )
        value = node.declare_parameter(spec.name, spec.default, descriptor).value
        raw[spec.name] = list(value) if isinstance(value, list | tuple) else value
    values = schema.check(raw, f"node {node.get_name()} parameter")
    node.add_on_set_parameters_callback(_refuse_changes)
    return values


def _refuse_changes(parameters: list[Parameter]) -> SetParametersResult:
    names = ", ".join(p.name for p in parameters)
    return SetParametersResult(
        successful=False,
        reason=f"{names}: parameters are fixed for a run; restart the node to change them",
    )


class PacedSimulation(Protocol):
    """What :func:`run_paced` drives: a node that publishes samples in order."""

    next_sample: int

    @property
    def sample_count(self) -> int: ...

    def publish_until(self, k_end: int) -> None: ...


BURST = 100  # samples published between executor turns when running as fast as possible


def wait_for_subscribers(
    node: Node, topics: list[str], wanted: int, timeout: float, executor: Any, stop: StopFlag
) -> None:
    """Block until every topic has ``wanted`` subscribers (e.g. the recorder); topics of
    other nodes count too, so a recorder is known to listen to all of a run's streams."""
    if wanted <= 0:
        return
    deadline = time.monotonic() + timeout
    while not stop.requested:
        counts = {t: node.count_subscribers(t) for t in topics}
        if all(c >= wanted for c in counts.values()):
            return
        if time.monotonic() > deadline:
            missing = sorted(t for t, c in counts.items() if c < wanted)
            raise VibTwinError(
                f"wait_for_subscribers = {wanted}: after wait_timeout = {timeout:g} s these "
                f"topics still have fewer subscribers: {missing}"
            )
        executor.spin_once(timeout_sec=0.02)


def all_acked(publishers: list[Any], timeout_s: float) -> bool:
    """Wait until every subscriber acknowledged what the publishers sent (bounded)."""
    deadline = Duration(seconds=timeout_s)
    return all(p.wait_for_all_acked(deadline) for p in publishers)


def run_paced(
    sim: PacedSimulation, executor: Any, stop: StopFlag, dt: float, real_time_factor: float
) -> None:
    """Publish every sample, paced at ``real_time_factor`` x wall clock (0: at once).

    Sample k is due at k dt / rtf after the start; a late loop catches up with several
    samples, so stamps stay uniform whatever the scheduling. As fast as possible, samples
    go in bursts; subscribers hold SENSOR_QOS depth, so a recorder may lag that far behind
    (longer runs belong to the offline ``vib-twin simulate``).
    """
    start = time.monotonic()
    while not stop.requested and sim.next_sample < sim.sample_count:
        if real_time_factor > 0.0:
            due = int((time.monotonic() - start) * real_time_factor / dt) + 1
            sim.publish_until(due)
            next_wall = start + sim.next_sample * dt / real_time_factor
            executor.spin_once(timeout_sec=max(0.0, next_wall - time.monotonic()))
        else:
            sim.publish_until(sim.next_sample + BURST)
            executor.spin_once(timeout_sec=0.0)


def run_main(body: Callable[[StopFlag], int], args: Sequence[str] | None = None) -> int:
    """Run a node body with signal handling; bad input ends with one line and status 2."""
    stop = StopFlag()
    init_ros(args)
    try:
        return body(stop)
    except VibTwinError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        if rclpy.utilities.ok():
            rclpy.shutdown()
