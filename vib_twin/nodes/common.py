"""What every vib_twin node shares: start-up, clean stop on signals, parameters, pacing."""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import tempfile
import time
from abc import ABCMeta, abstractmethod
from collections.abc import Callable, Collection, Iterable, Sequence
from typing import Any, NoReturn, Protocol

import rclpy
import rclpy.utilities
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSCompatibility, qos_check_compatible
from rclpy.signals import SignalHandlerOptions

from vib_twin.config import ParameterValue, Schema, as_float
from vib_twin.errors import VibTwinError
from vib_twin.nodes.node_help import NodeInterface, help_text
from vib_twin.nodes.ros_args import (
    ROS_ARGUMENT_ERRORS,
    check_ros_args,
    one_ros_error_line,
    split_ros_args,
)
from vib_twin.nodes.take import Inbox
from vib_twin.ros_domain import parse_domain_id
from vib_twin.ros_interface import CONFIG_TOPIC, TopicSpec, config_message, message_class
from vib_twin.stopping import STOP


class StopFlag:
    """SIGINT/SIGTERM recorded (:data:`vib_twin.stopping.STOP`, polled: the one mechanism of
    every command and node); loops poll it so nodes stop within their spin timeout.

    rclpy's own handlers are not installed: they shut the context down under our feet,
    and we need to finish the bag or the publish queue first.
    """

    def __init__(self) -> None:
        STOP.install(raising=False)

    @property
    def requested(self) -> bool:
        return STOP.requested

    @property
    def signal_name(self) -> str:
        return STOP.signal_name


def log(node: Node) -> Any:
    """The node's rcutils logger (rclpy leaves ``get_logger`` unannotated)."""
    return Node.get_logger(node)


def init_ros(args: Sequence[str] | None) -> None:
    """``rclpy.init``. Arguments rcl refuses raise (:data:`ROS_ARGUMENT_ERRORS`) after rcl
    logged ``Failed to parse global arguments`` on stderr: that line is held back, the
    error says more; what rcl logs when it starts is passed on."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(
                args=list(args) if args is not None else None,
                signal_handler_options=SignalHandlerOptions.NO,
            )
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        sys.stderr.write(held.read().decode(errors="replace"))


def make_executor(node: Node) -> SingleThreadedExecutor:
    """One executor for the node's life (``rclpy.spin_once`` builds a new one per call)."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    return executor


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
    """What :func:`run_paced` and :func:`run_on_deadlines` drive (a :class:`TwinNode`)."""

    next_sample: int

    @property
    def sample_count(self) -> int: ...

    def publish_until(self, k_end: int) -> None: ...

    def prepare(self, k: int) -> list[tuple[Any, Any]]: ...


BURST = 100  # samples published between executor turns when running as fast as possible


def wait_for_subscribers(
    node: Node, topics: list[str], wanted: int, timeout: float, executor: Any, stop: StopFlag
) -> None:
    """Block until every topic has ``wanted`` subscribers (e.g. the recorder); topics of
    other nodes count too, so a recorder is known to listen to all of a run's streams.

    For this node's own publishers the middleware's matched count must reach ``wanted``
    as well: the graph learns of a subscription before the writer has matched it, and a
    first sample sent in between is lost to it (seen on a slow machine: /clock's first)."""
    if wanted <= 0:
        return
    own = [p for p in node.publishers if p.topic_name in topics]
    deadline = time.monotonic() + timeout
    while not stop.requested:
        counts = {t: node.count_subscribers(t) for t in topics}
        for publisher in own:
            counts[publisher.topic_name] = min(
                counts[publisher.topic_name], publisher.get_subscription_count()
            )
        if all(c >= wanted for c in counts.values()):
            return
        if time.monotonic() > deadline:
            missing = sorted(t for t, c in counts.items() if c < wanted)
            raise VibTwinError(
                f"wait_for_subscribers = {wanted}: after wait_timeout = {timeout:g} s these "
                f"topics still have fewer subscribers: {missing}"
            )
        executor.spin_once(timeout_sec=0.02)


def compatible_subscribers(node: Node, publisher: Any) -> int:
    """Subscriptions to the publisher's topic on the graph that it can match: of its type,
    with a QoS it can serve (one that asks, e.g., transient-local of a volatile publisher, or
    another type, never matches).

    Both profiles as the graph has them: the publisher's own, with its unset deadline and
    lease, would read as incompatible with the infinite ones a discovered subscriber shows."""
    topic = publisher.topic_name
    subscriptions = node.get_subscriptions_info_by_topic(topic)
    own = [
        info
        for info in node.get_publishers_info_by_topic(topic)
        if info.node_name == node.get_name() and info.node_namespace == node.get_namespace()
    ]
    if not own:  # not in the graph yet: wait for every subscription
        return len(subscriptions)
    return sum(
        1
        for info in subscriptions
        if info.topic_type == own[0].topic_type
        and qos_check_compatible(own[0].qos_profile, info.qos_profile)[0] != QoSCompatibility.ERROR
    )


def wait_for_matches(
    node: Node, publishers: list[Any], timeout: float, executor: Any, stop: StopFlag
) -> dict[str, tuple[int, int]]:
    """Block until every publisher has matched each subscription to its topic that the graph
    lists and its QoS can match, or ``timeout`` passed; per topic (matched, found).

    The graph lists a subscription before the middleware has matched the writer to it, and
    what is sent in between never reaches that subscriber (the first ms of a replay were
    lost so to a subscriber that had run for seconds)."""
    deadline = time.monotonic() + timeout
    while True:
        counts = {
            p.topic_name: (p.get_subscription_count(), compatible_subscribers(node, p))
            for p in publishers
        }
        done = all(matched >= found for matched, found in counts.values())
        if done or stop.requested or time.monotonic() > deadline:
            return counts
        executor.spin_once(timeout_sec=0.02)


SERVICE_PERIOD = 0.1  # s between executor turns (parameter services) of a :func:`serve` loop


def serve(
    inbox: Inbox,
    handle: Callable[[int, Any], None],
    executor: Any,
    stop: StopFlag,
    done: Callable[[float], bool] = lambda now: False,
) -> None:
    """Hand every message the inbox takes to ``handle`` (subscription index, message) until a
    stop request or ``done(now)``, sleeping on the inbox while nothing is queued; the
    executor gets a turn every SERVICE_PERIOD (a turn may take a message too: see take.py)."""
    last_spin = 0.0
    while not stop.requested:
        taken = inbox.take_all()
        for index, msg in taken:
            handle(index, msg)
        now = time.monotonic()
        if done(now):
            return
        if now - last_spin > SERVICE_PERIOD:
            executor.spin_once(timeout_sec=0.0)
            last_spin = now
        if not taken:
            inbox.wait(0.05)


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


class PublishTiming:
    """Publish instants against their deadlines, kept as histograms (bounded memory).

    Lateness = publish instant - deadline; period jitter = |interval between consecutive
    publishes - nominal period|; both on the monotonic clock, binned at 10 us up to 100 ms
    (the maxima are exact). A sample is late when published more than ``late_after_ns``
    (default: one period) after its deadline.
    """

    BIN_NS = 10_000
    BINS = 10_000

    def __init__(self, period_ns: float, late_after_ns: float | None = None) -> None:
        self.period_ns = period_ns
        self.late_after_ns = period_ns if late_after_ns is None else late_after_ns
        self.count = 0
        self.late = 0
        self.max_lateness_ns = 0
        self.max_jitter_ns = 0.0
        self.lateness_bins = [0] * (self.BINS + 1)
        self.jitter_bins = [0] * (self.BINS + 1)
        self._last_ns: int | None = None
        self.scheduling = "normal scheduling"

    def record(self, sent_ns: int, due_ns: int) -> None:
        lateness = max(0, sent_ns - due_ns)
        self.count += 1
        if lateness > self.late_after_ns:
            self.late += 1
        self.max_lateness_ns = max(self.max_lateness_ns, lateness)
        self.lateness_bins[min(lateness // self.BIN_NS, self.BINS)] += 1
        if self._last_ns is not None:
            jitter = abs(sent_ns - self._last_ns - self.period_ns)
            self.max_jitter_ns = max(self.max_jitter_ns, jitter)
            self.jitter_bins[min(int(jitter // self.BIN_NS), self.BINS)] += 1
        self._last_ns = sent_ns

    def _percentile_ns(self, bins: list[int], q: float, exact_max: float) -> float:
        """Upper edge of the bin holding the q-quantile (never above the exact max)."""
        total = sum(bins)
        if total == 0:
            return 0.0
        wanted = q * total
        seen = 0
        for i, n in enumerate(bins):
            seen += n
            if seen >= wanted:
                return min(float((i + 1) * self.BIN_NS), float(exact_max))
        return float(exact_max)

    def summary(self) -> str:
        """One line, parsed by the benchmark (``bench/jitter.py``)."""
        p99_late = self._percentile_ns(self.lateness_bins, 0.99, self.max_lateness_ns)
        p99_jit = self._percentile_ns(self.jitter_bins, 0.99, self.max_jitter_ns)
        percent = 100.0 * self.late / max(self.count, 1)
        return (
            f"publish timing: {self.count} samples, {self.late} late (> "
            f"{self.late_after_ns * 1e-6:g} ms after the deadline, {percent:.3g} %), lateness "
            f"p99 {p99_late * 1e-6:.3f} ms max {self.max_lateness_ns * 1e-6:.3f} ms, period "
            f"jitter p99 {p99_jit * 1e-6:.3f} ms max {self.max_jitter_ns * 1e-6:.3f} ms; "
            f"{self.scheduling}"
        )


SERVICE_PERIOD_NS = 100_000_000  # an executor turn (parameter services) every 0.1 s ...
SERVICE_SLACK_NS = 600_000  # ... when this long is left to the next deadline (a turn: ~0.3 ms)
LONGEST_SLEEP_S = 0.05  # a slow schedule still sees a stop request this soon
PR_SET_TIMERSLACK = 29


def fine_timer_slack() -> None:
    """Wake from sleeps within ~1 us of the deadline, not Linux's default 50 us slack."""
    if sys.platform != "linux":
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_TIMERSLACK, 1000, 0, 0, 0)
    except (OSError, AttributeError):
        pass


REALTIME_ENV = "VIB_TWIN_REALTIME_PRIORITY"
DEFAULT_REALTIME_PRIORITY = 10


def _set_policy(policy: int, priority: int) -> int:
    """Every thread of this process to ``policy``; the count set (PermissionError if none)."""
    done = 0
    for tid in sorted(int(t) for t in os.listdir("/proc/self/task")):
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
            done += 1
        except ProcessLookupError:  # the thread ended meanwhile
            continue
    return done


def request_realtime() -> str:
    """SCHED_FIFO for every thread of the process, if allowed; says what it got.

    All threads, not only the publishing loop: the loop shares mutexes with the
    middleware's threads (a writer's history, acknowledgements), and one of them preempted
    while holding one would stall the loop (priority inversion: with the loop alone at
    SCHED_FIFO, publishes blocked on a mutex for milliseconds were measured).
    Priority ``VIB_TWIN_REALTIME_PRIORITY`` (default 10, just above normal tasks; 0 = off).
    Without CAP_SYS_NICE or an rtprio limit the run goes on at normal priority.
    """
    text = os.environ.get(REALTIME_ENV, str(DEFAULT_REALTIME_PRIORITY))
    try:
        priority = int(text)
    except ValueError:
        return f"normal scheduling ({REALTIME_ENV}={text!r} is not an integer)"
    if priority <= 0:
        return f"normal scheduling ({REALTIME_ENV}={priority})"
    if not sys.platform.startswith("linux"):
        return "normal scheduling (SCHED_FIFO is used on Linux only)"
    priority = min(priority, os.sched_get_priority_max(os.SCHED_FIFO))
    try:
        threads = _set_policy(os.SCHED_FIFO, priority)
    except PermissionError as exc:
        release_realtime()
        return f"normal scheduling (SCHED_FIFO not permitted: {exc.strerror})"
    except OSError as exc:
        release_realtime()
        return f"normal scheduling (SCHED_FIFO failed: {exc})"
    return f"SCHED_FIFO priority {priority}, {threads} threads"


def release_realtime() -> None:
    """Back to normal scheduling (every thread)."""
    if sys.platform.startswith("linux"):
        try:
            _set_policy(os.SCHED_OTHER, 0)
        except OSError:
            pass


def run_on_deadlines(
    sim: PacedSimulation, executor: Any, stop: StopFlag, dt: float, real_time_factor: float
) -> PublishTiming:
    """Publish sample k at its deadline, start + k dt / ``real_time_factor`` (monotonic).

    A dedicated loop, not an rclpy timer or an executor wait: sample k's messages are built
    (the model stepped) right after k - 1 went out, then the loop sleeps until k's deadline
    and only publishes. The deadlines are absolute, so a late sample is sent at once and
    the ones after it catch up without drift; stamps stay k dt whatever the scheduling.
    The executor gets a turn (parameter services) every 0.1 s when there is time for it.
    Objects alive at the start are frozen out of the cyclic garbage collector, so no full
    collection scans them mid-run (measured: a full pass over the ~160,000 objects of a
    started node takes ~130 ms). The node's threads ask for SCHED_FIFO for the run
    (:func:`request_realtime`), so normal-priority processes do not preempt the loop.
    """
    period_ns = dt * 1e9 / real_time_factor
    timing = PublishTiming(period_ns)
    k = sim.next_sample
    if k >= sim.sample_count or stop.requested:
        return timing
    fine_timer_slack()
    timing.scheduling = request_realtime()
    gc.freeze()  # (no gc.collect() first: it is the very pass that takes ~130 ms)
    try:
        batch = sim.prepare(k)
        start = time.monotonic_ns() - round(k * period_ns)
        next_service = start + SERVICE_PERIOD_NS
        while not stop.requested:
            due = start + round(k * period_ns)
            now = time.monotonic_ns()
            if now < due:
                wait = due - now
                if now >= next_service and wait > SERVICE_SLACK_NS:
                    executor.spin_once(timeout_sec=0.0)
                    next_service = now + SERVICE_PERIOD_NS
                else:
                    time.sleep(min(wait * 1e-9, LONGEST_SLEEP_S))
                continue
            for publisher, msg in batch:
                publisher.publish(msg)
            timing.record(now, due)
            k += 1
            sim.next_sample = k
            if k >= sim.sample_count:
                break
            batch = sim.prepare(k)
    finally:
        gc.unfreeze()
        release_realtime()
    return timing


PUBLICATION_MODE_ENV = "RMW_FASTRTPS_PUBLICATION_MODE"


def prefer_asynchronous_publication() -> None:
    """Fast DDS sends from its own thread in this process (unless the user chose a mode):
    for the deadline loops of the 1 kHz sims. Published synchronously, /clock (a bounded
    message type) stalls the loop for milliseconds once every history depth or so of
    samples on a small machine, and the samples after the stall go out late;
    asynchronously, ``publish`` only queues the sample (its source timestamp is still
    taken there). Call before ``rclpy.init``."""
    os.environ.setdefault(PUBLICATION_MODE_ENV, "ASYNCHRONOUS")


class LiveNode(Node, metaclass=ABCMeta):
    """A node as :func:`run_node` runs it: built (parameters checked, publishers and
    subscriptions made), then :meth:`run` until its work is done or a stop is requested."""

    def __init__(self, name: str, schema: Schema | None = None) -> None:
        super().__init__(name)
        self.values = {} if schema is None else declare_schema(self, schema)  # ROS parameters

    @abstractmethod
    def run(self, executor: SingleThreadedExecutor, stop: StopFlag) -> int:
        """The node's work; its exit status (0 after a signal too)."""


class TwinNode(LiveNode):
    """A twin's node: its checked parameters, a publisher per topic it publishes and the
    run description, sent once on ``CONFIG_TOPIC``. A sim that publishes samples in order
    (:meth:`run_samples`) builds sample k's (publisher, message) pairs in :meth:`prepare`."""

    def __init__(self, name: str, schema: Schema) -> None:
        super().__init__(name, schema)
        self.publishers_by_topic: dict[str, Any] = {}
        self.next_sample = 0
        self.sample_count = 0

    def advertise(
        self, topics: Iterable[TopicSpec], config: str, own: Collection[str] | None = None
    ) -> None:
        """Publishers of ``topics`` (those in ``own``, if given); ``config`` goes out."""
        for spec in topics:
            if own is None or spec.name in own:
                self.publishers_by_topic[spec.name] = self.create_publisher(
                    message_class(spec.msgtype), spec.name, spec.qos
                )
        self.publishers_by_topic[CONFIG_TOPIC].publish(config_message(config))

    def data_publishers(self) -> list[Any]:
        return [p for t, p in self.publishers_by_topic.items() if t != CONFIG_TOPIC]

    def wait_for_recorders(self, executor: Any, stop: StopFlag, *also: str) -> None:
        """:func:`wait_for_subscribers` on the data topics (and ``also``) as the
        parameters ``wait_for_subscribers`` and ``wait_timeout`` ask."""
        wait_for_subscribers(
            self,
            [t for t in self.publishers_by_topic if t != CONFIG_TOPIC] + list(also),
            int(as_float(self.values, "wait_for_subscribers")),
            as_float(self.values, "wait_timeout"),
            executor,
            stop,
        )

    # a sim that publishes samples in order: step the model to sample k, its (publisher,
    # message) pairs (the lockstep rig has none: it steps on commands)
    prepare: Callable[[int], list[tuple[Any, Any]]]

    def publish_until(self, k_end: int) -> None:
        """Publish samples up to (not including) ``k_end``, stepping the model."""
        for k in range(self.next_sample, min(k_end, self.sample_count)):
            for publisher, msg in self.prepare(k):
                publisher.publish(msg)
            self.next_sample = k + 1

    def done_text(self, delivered: bool) -> str:
        return f"scenario done: {self.sample_count} samples" + (
            "" if delivered else " (some subscribers did not acknowledge all samples)"
        )

    def run_samples(self, executor: Any, stop: StopFlag, dt: float) -> int:
        """Publish every sample at ``real_time_factor``: on deadlines (> 0) or as fast as
        possible (0); then wait for the acknowledgements and say how the run ended."""
        rtf = as_float(self.values, "real_time_factor")
        timing = None
        if rtf > 0.0:
            timing = run_on_deadlines(self, executor, stop, dt, rtf)
        else:
            run_paced(self, executor, stop, dt, rtf)
        # On a signal, exit within a second; at a scenario's end, make sure it all arrived.
        delivered = all_acked(self.data_publishers(), 0.3 if stop.requested else 5.0)
        log(self).info(
            f"{stop.signal_name}: stopped at sample {self.next_sample}/{self.sample_count}"
            if stop.requested
            else self.done_text(delivered)
        )
        if timing is not None:
            log(self).info(timing.summary())
        return 0


def run_node(
    interface: NodeInterface,
    build: Callable[[list[str]], LiveNode],
    args: Sequence[str] | None = None,
) -> NoReturn:
    """Run an executable's node and exit with its status: the one lifecycle of every node.

    ``--help``, refused arguments, signals and errors as :func:`run_main`; ``build`` gets
    the command line after the program name (its own arguments and the ``--ros-args``
    sections) once rclpy is initialised, and the node is torn down (its executor, the node,
    rclpy) however :meth:`LiveNode.run` ends."""
    argv = list(sys.argv if args is None else args)

    def body(stop: StopFlag) -> int:
        try:
            node = build(argv[1:])
        except ROS_ARGUMENT_ERRORS as exc:  # what check_ros_args did not foresee
            raise VibTwinError(one_ros_error_line(exc)) from None
        executor = make_executor(node)
        try:
            return node.run(executor, stop)
        finally:
            executor.shutdown(timeout_sec=0.5)
            Node.destroy_node(node)

    sys.exit(run_main(body, argv, interface))


def run_main(
    body: Callable[[StopFlag], int],
    args: Sequence[str] | None = None,
    interface: NodeInterface | None = None,
) -> int:
    """Run a node body with signal handling; bad input ends with one line and status 2.

    With ``interface``, ``-h``/``--help`` outside ``--ros-args`` prints the node's help and
    returns 0 before rclpy is initialised (no context, no node, no DDS participant). A node
    of ROS parameters only (no ``options``) refuses any other argument outside
    ``--ros-args``, which rcl would silently ignore; an argparse node's own arguments are
    its body's, and rclpy sees only the ``--ros-args`` sections. Those are checked first
    (:func:`check_ros_args`: the node's schema, ROS's rules), so what the node would ignore
    or rcl would raise on is refused in one line before rclpy starts."""
    argv = list(sys.argv if args is None else args)
    own, ros = split_ros_args(argv[1:])
    ros_args: Sequence[str] | None = args
    if interface is not None:
        if "-h" in own or "--help" in own:
            print(help_text(interface), end="")
            return 0
        if interface.options is None and own:
            print(
                f"error: {interface.executable}: unknown argument {own[0]!r}; parameters are "
                "given as --ros-args -p NAME:=VALUE (see --help)",
                file=sys.stderr,
            )
            return 2
        if interface.options is not None:
            ros_args = argv[:1] + ros
        try:
            check_ros_args(ros, interface.executable, interface.schema)
            if os.environ.get("ROS_DOMAIN_ID", "").strip():  # rcl: "not an integral number"
                parse_domain_id(os.environ["ROS_DOMAIN_ID"], unset="for domain 0")
        except VibTwinError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    stop = StopFlag()
    try:
        init_ros(ros_args)
    except ROS_ARGUMENT_ERRORS as exc:
        print(f"error: {one_ros_error_line(exc)}", file=sys.stderr)
        return 2
    try:
        return body(stop)
    except VibTwinError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        if rclpy.utilities.ok():
            rclpy.shutdown()
