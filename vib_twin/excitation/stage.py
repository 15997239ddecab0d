"""Prescribed motion of an XY stage on a vibration-isolation table.

Each stage axis (joints ``stage_x``, ``stage_y``) moves with a prescribed position,
velocity and acceleration (m, m/s, m/s^2). The trajectory node publishes the planned
motion as a ``trajectory_msgs/JointTrajectory`` whose points are those of a
:class:`StageTrajectory`; the simulator rebuilds the motion from the points with one rule:

    between consecutive points, position is the cubic Hermite polynomial through
    (position, velocity) at both ends; acceleration is its second derivative (linear
    within a segment, jerk constant).

That rule is exact for a profile polynomial of degree <= 3 between points, so the
planners (:class:`AxisMove`, :func:`plan_moves`, :func:`raster_scan`) put a point at every
breakpoint; :func:`sine_trajectory` is not polynomial, so there the rule is only close.

Conventions: a :class:`Breakpoint`, and a point built here, carries the acceleration and
jerk of the phase that *starts* at it (right limits), so :meth:`StageTrajectory.evaluate`
is right-continuous. Times closer than :data:`TIME_RESOLUTION` are one point: shorter
phases and dwells are refused or dropped (see :class:`AxisMove`), and breakpoints of
different joints within it (round-off of sums equal on paper) merge at the later time.
Conditioning: the Hermite acceleration on a segment of length h carries a round-off of
about 6 ulp(position) / h^2, so joints with distinct breakpoints microseconds apart are
exact on paper but not in float64.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from vib_twin.excitation.checks import check_real
from vib_twin.excitation.errors import ExcitationError

FloatArray = NDArray[np.float64]

#: Joint names of the XY stage.
STAGE_JOINTS: tuple[str, str] = ("stage_x", "stage_y")

#: Shortest time interval (s) between points: the resolution of a ROS
#: builtin_interfaces/Duration (time_from_start of a JointTrajectoryPoint).
TIME_RESOLUTION = 1e-9

# Relative slack of the feasibility checks, so an exactly critical move (e.g. stroke equal
# to speed^2 / acceleration, whose float64 evaluation lands a few ulp either side) passes.
_FEASIBILITY_RTOL = 1e-9

# Most points sine_trajectory will make (8 arrays of this length, ~80 MB per joint).
_MAX_SINE_POINTS = 10_000_000


def _check_dwell(owner: str, name: str, value: object) -> float:
    x = check_real(owner, name, value, "s", minimum=0.0, strict=False)
    if 0.0 < x < TIME_RESOLUTION:
        raise ExcitationError(
            f"{owner}.{name} = {value!r} s is invalid; it must be 0 or at least the "
            f"{TIME_RESOLUTION:g} s time resolution"
        )
    return x


def _check_joint_names(owner: str, names: object) -> tuple[str, ...]:
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise ExcitationError(
            f"{owner}: joint_names = {names!r} is invalid; it must be a sequence of joint "
            "names such as ('stage_x', 'stage_y')"
        )
    out = tuple(names)
    if not out:
        raise ExcitationError(f"{owner}: joint_names is empty; it must name at least one joint")
    for i, name in enumerate(out):
        if not isinstance(name, str) or not name.strip():
            raise ExcitationError(
                f"{owner}: joint_names[{i}] = {name!r} is invalid; joint names must be "
                "non-empty strings"
            )
    repeated = [name for i, name in enumerate(out) if name in out[:i]]
    if repeated:
        raise ExcitationError(
            f"{owner}: joint name {repeated[0]!r} is duplicated in joint_names = {out}; "
            "joint names must be unique"
        )
    return out


def _float_array(owner: str, name: str, value: object, unit: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ExcitationError(
            f"{owner}.{name} cannot be read as an array of numbers ({unit}): {exc}"
        ) from None
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f"[{', '.join(map(str, idx))}]" if idx else ""
        raise ExcitationError(
            f"{owner}.{name}{where} = {float(arr[idx])!r} {unit} is invalid; values must be finite"
        )
    return arr


# ------------------------------------------------------------------------ moves


@dataclass(frozen=True)
class Breakpoint:
    """State of one axis at a breakpoint of its motion profile (position and velocity are
    continuous; acceleration and jerk are those of the phase that starts here)."""

    time: float  # s
    position: float  # m
    velocity: float  # m/s
    acceleration: float  # m/s^2, right limit
    jerk: float = 0.0  # m/s^3, on the phase that starts here


@dataclass(frozen=True)
class _Shape:
    """Phase durations (s) of a move in its own direction; jerk 0 means trapezoidal."""

    t_jerk: float  # each jerk phase (S-curve only; 0 for trapezoidal)
    t_accel: float  # constant-acceleration phase
    t_cruise: float  # constant-speed phase
    peak_acceleration: float  # m/s^2, reached
    peak_speed: float  # m/s, reached
    jerk: float  # m/s^3, 0 for trapezoidal


@dataclass(frozen=True)
class AxisMove:
    """One point-to-point move of one axis, from rest to rest.

    ``stroke`` (m) is signed: its sign is the direction. The move accelerates at
    ``acceleration`` up to the cruise ``speed``, cruises, and decelerates symmetrically.
    With ``jerk=None`` the velocity profile is trapezoidal (acceleration jumps between 0
    and +-acceleration); with a ``jerk`` it is the 7-phase jerk-limited S-curve: jerk
    +j, 0, -j while speeding up, cruise, -j, 0, +j while slowing down.

    The full profile must fit -- nothing is silently reshaped:

    * trapezoidal: |stroke| >= speed^2 / acceleration (the highest speed a stroke allows
      is sqrt(|stroke| acceleration));
    * S-curve: speed >= acceleration^2 / jerk (so the acceleration phase reaches
      ``acceleration``) and |stroke| >= speed (speed / acceleration + acceleration / jerk)
      (the distance to reach ``speed`` and stop).

    At equality (to a relative 1e-9, for round-off) the cruise or constant-acceleration
    phase has zero length: the triangular (trapezoidal) or minimal (S-curve) profile.
    Whenever such a phase would come out between 0 and 1 ns long (the time resolution), it
    is dropped and the speed or acceleration is changed by the tiny amount (relative
    ~1e-9; lowered where that is well-conditioned, else up or down) that makes the stroke
    exact. :attr:`peak_speed` and :attr:`peak_acceleration` are the values reached.

    ``dwell_before`` and ``dwell_after`` (s) hold the axis at rest before and after the
    motion (0 or at least 1 ns); ``dwell_before`` lets a joint wait for another one in
    :func:`plan_moves` (e.g. the step axis of a raster scan).
    """

    stroke: float  # m, signed
    speed: float  # m/s, cruise speed
    acceleration: float  # m/s^2
    jerk: float | None = None  # m/s^3; None = trapezoidal velocity
    dwell_after: float = 0.0  # s
    dwell_before: float = 0.0  # s
    _shape: _Shape = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        stroke = check_real(owner, "stroke", self.stroke, "m")
        if stroke == 0.0:
            raise ExcitationError(
                f"{owner}.stroke = {self.stroke!r} m is invalid; it must be a finite non-zero "
                "distance (|stroke| > 0; its sign is the direction of the move)"
            )
        speed = check_real(owner, "speed", self.speed, "m/s", minimum=0.0)
        accel = check_real(owner, "acceleration", self.acceleration, "m/s^2", minimum=0.0)
        jerk = None
        if self.jerk is not None:
            try:
                jerk = check_real(owner, "jerk", self.jerk, "m/s^3", minimum=0.0)
            except ExcitationError as exc:
                raise ExcitationError(f"{exc} (or None for a trapezoidal profile)") from None
        _check_dwell(owner, "dwell_after", self.dwell_after)
        _check_dwell(owner, "dwell_before", self.dwell_before)
        length = abs(stroke)
        if jerk is None:
            shape = _trapezoid_shape(stroke, length, speed, accel)
        else:
            shape = _s_curve_shape(stroke, length, speed, accel, jerk)
        object.__setattr__(self, "_shape", shape)

    # -- timing ---------------------------------------------------------------

    @property
    def peak_speed(self) -> float:
        """Speed reached (m/s): ``speed``, up to the 1 ns rule of the class docstring."""
        return self._shape.peak_speed

    @property
    def peak_acceleration(self) -> float:
        """Acceleration reached (m/s^2): ``acceleration``, up to the 1 ns rule."""
        return self._shape.peak_acceleration

    @property
    def motion_time(self) -> float:
        """Time (s) from leaving rest to stopping, dwells excluded."""
        return sum(h for h, _, _ in self._motion_phases())

    @property
    def duration(self) -> float:
        """Time (s) the move occupies: dwell_before + motion_time + dwell_after."""
        return float(self.dwell_before) + self.motion_time + float(self.dwell_after)

    def _motion_phases(self) -> list[tuple[float, float, float]]:
        """(duration, acceleration at start, jerk) of each motion phase, signed."""
        s = self._shape
        d = math.copysign(1.0, self.stroke)
        a, j = s.peak_acceleration, s.jerk
        if j == 0.0:
            phases = [(s.t_accel, a, 0.0), (s.t_cruise, 0.0, 0.0), (s.t_accel, -a, 0.0)]
        else:
            phases = [
                (s.t_jerk, 0.0, j),
                (s.t_accel, a, 0.0),
                (s.t_jerk, a, -j),
                (s.t_cruise, 0.0, 0.0),
                (s.t_jerk, 0.0, -j),
                (s.t_accel, -a, 0.0),
                (s.t_jerk, -a, j),
            ]
        return [(h, d * a0, d * jk) for h, a0, jk in phases if h > 0.0]

    def breakpoints(self, t0: float = 0.0, p0: float = 0.0) -> list[Breakpoint]:
        """Breakpoints of the move started at time ``t0`` (s) from position ``p0`` (m).

        In order: start of ``dwell_before`` (if any), start of each motion phase
        (accel / cruise / decel, or the 7 S-curve phases; zero-length phases omitted),
        end of motion, end of ``dwell_after`` (if any). Accelerations and jerks are right
        limits; the last breakpoint is at rest at ``p0 + stroke`` with a = j = 0.
        """
        owner = f"{type(self).__name__}.breakpoints"
        t = check_real(owner, "t0", t0, "s")
        p = check_real(owner, "p0", p0, "m")
        p_end = p + float(self.stroke)
        out: list[Breakpoint] = []
        if self.dwell_before > 0.0:
            out.append(Breakpoint(t, p, 0.0, 0.0, 0.0))
            t += float(self.dwell_before)
        v = 0.0
        for h, a, j in self._motion_phases():
            out.append(Breakpoint(t, p, v, a, j))
            p += h * (v + h * (a / 2.0 + h * j / 6.0))
            v += h * (a + h * j / 2.0)
            t += h
        # The integrated end state equals (p0 + stroke, 0) up to round-off; store it exact.
        out.append(Breakpoint(t, p_end, 0.0, 0.0, 0.0))
        if self.dwell_after > 0.0:
            out.append(Breakpoint(t + float(self.dwell_after), p_end, 0.0, 0.0, 0.0))
        return out


def _too_short_phase(owner: str, what: str, seconds: float) -> ExcitationError:
    return ExcitationError(
        f"{owner}: {what} = {seconds:.6g} s is shorter than the {TIME_RESOLUTION:g} s time "
        "resolution"
    )


def _trapezoid_shape(stroke: float, length: float, speed: float, accel: float) -> _Shape:
    owner = "AxisMove"
    t_acc = speed / accel
    if t_acc < TIME_RESOLUTION:
        raise _too_short_phase(
            owner, f"the acceleration phase speed/acceleration = {speed!r}/{accel!r}", t_acc
        )
    need = speed * speed / accel
    if length < need * (1.0 - _FEASIBILITY_RTOL):
        raise ExcitationError(
            f"{owner}.speed = {speed!r} m/s is too high for stroke = {stroke!r} m at "
            f"acceleration = {accel!r} m/s^2: reaching it and stopping needs "
            f"|stroke| >= speed^2/acceleration = {need:.6g} m; the highest speed this stroke "
            f"allows at this acceleration is sqrt(|stroke|*acceleration) = "
            f"{math.sqrt(length * accel):.6g} m/s"
        )
    t_cruise = length / speed - t_acc
    if t_cruise < TIME_RESOLUTION:  # critical stroke: triangular, exact distance
        t_cruise = 0.0
        if length >= need:  # a little long: keep the speed, accelerate a little less
            accel = speed * speed / length
        else:  # short by round-off: keep the acceleration, a little less speed
            speed = math.sqrt(length * accel)
        t_acc = speed / accel
    return _Shape(0.0, t_acc, t_cruise, accel, speed, 0.0)


def _s_curve_shape(stroke: float, length: float, speed: float, accel: float, jerk: float) -> _Shape:
    owner = "AxisMove"
    t_j = accel / jerk
    if t_j < TIME_RESOLUTION:
        raise _too_short_phase(
            owner,
            f"the jerk phase acceleration/jerk = {accel!r}/{jerk!r} (lower jerk, or "
            "jerk=None for a trapezoidal profile)",
            t_j,
        )
    v_min = accel * accel / jerk
    if speed < v_min * (1.0 - _FEASIBILITY_RTOL):
        raise ExcitationError(
            f"{owner}.speed = {speed!r} m/s is too low for acceleration = {accel!r} m/s^2 at "
            f"jerk = {jerk!r} m/s^3: the S-curve's constant-acceleration phase needs "
            f"speed >= acceleration^2/jerk = {v_min:.6g} m/s (or acceleration <= "
            f"sqrt(speed*jerk) = {math.sqrt(speed * jerk):.6g} m/s^2, or jerk >= "
            f"acceleration^2/speed = {accel * accel / speed:.6g} m/s^3)"
        )
    need = speed * (speed / accel + accel / jerk)

    def highest_speed(a: float) -> float:  # root of v^2/a + v a/j = |stroke|
        r = a / jerk
        return 0.5 * a * (-r + math.sqrt(r * r + 4.0 * length / a))

    if length < need * (1.0 - _FEASIBILITY_RTOL):
        v_max = highest_speed(accel)
        if v_max >= v_min:
            tail = (
                "the highest speed this stroke allows at this acceleration and jerk is "
                f"{v_max:.6g} m/s"
            )
        else:
            tail = (
                "this stroke is shorter than the shortest full S-curve at this acceleration "
                f"and jerk, 2*acceleration^3/jerk^2 = {2.0 * accel**3 / jerk**2:.6g} m; "
                "lower acceleration or raise jerk"
            )
        raise ExcitationError(
            f"{owner}.speed = {speed!r} m/s is too high for stroke = {stroke!r} m at "
            f"acceleration = {accel!r} m/s^2 and jerk = {jerk!r} m/s^3: reaching it and "
            f"stopping needs |stroke| >= speed*(speed/acceleration + acceleration/jerk) = "
            f"{need:.6g} m; {tail}"
        )
    # Near-critical values (a phase of 0..1 ns) are made exactly critical by changing the
    # speed or the acceleration by that round-off (relative ~1e-9).
    if speed < v_min:  # slow by round-off: the acceleration reached is sqrt(speed jerk)
        accel = math.sqrt(speed * jerk)
        t_j = accel / jerk
    t_a = speed / accel - t_j
    if t_a < TIME_RESOLUTION:  # critical speed: no constant-acceleration phase
        t_a = 0.0
        speed = jerk * t_j * t_j
    t_c = length / speed - (2.0 * t_j + t_a)
    if t_c < TIME_RESOLUTION:  # critical stroke: no cruise; the speed that fits exactly
        t_c = 0.0
        # (Keeping the speed and lowering the acceleration instead is ill-conditioned near
        # speed = acceleration^2/jerk, where the distance is stationary in acceleration.)
        speed = highest_speed(accel)
        t_a = speed / accel - t_j
        if t_a < TIME_RESOLUTION:  # doubly critical: the shortest S-curve for this stroke
            t_a = 0.0
            t_j = (length / (2.0 * jerk)) ** (1.0 / 3.0)
    a_peak = jerk * t_j
    v_peak = a_peak * (t_j + t_a)
    return _Shape(t_j, t_a, t_c, a_peak, v_peak, jerk)


def _breakpoint_state(
    points: Sequence[Breakpoint], t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact state of a piecewise-polynomial profile at times ``t`` >= its first point.

    Taylor expansion from the latest breakpoint at or before t with its (right-limit)
    acceleration and jerk; the last breakpoint, at rest with a = j = 0, holds after it.
    """
    bt, bp, bv, ba, bj = np.array([dataclasses.astuple(b) for b in points]).T
    k = np.clip(np.searchsorted(bt, t, side="right") - 1, 0, bt.size - 1)
    tau = t - bt[k]
    p: FloatArray = bp[k] + tau * (bv[k] + tau * (ba[k] / 2.0 + tau * bj[k] / 6.0))
    v: FloatArray = bv[k] + tau * (ba[k] + tau * bj[k] / 2.0)
    a: FloatArray = ba[k] + tau * bj[k]
    return p, v, a


# ------------------------------------------------------------------- trajectory


@dataclass(frozen=True, eq=False)
class StageTrajectory:
    """Points of a multi-joint trajectory and their cubic-Hermite reconstruction.

    ``time`` (K,) s, strictly increasing; ``position``, ``velocity``, ``acceleration``
    (K, J) in m, m/s, m/s^2, column j for ``joint_names[j]`` -- the fields of the
    JointTrajectory points. :meth:`evaluate` applies the reconstruction rule (cubic
    Hermite through position and velocity; point accelerations are not used by it).
    Before the first point the state is held at the first point's position with zero
    velocity and acceleration, after the last point at the last one's. The arrays are
    private read-only copies.
    """

    joint_names: tuple[str, ...]
    time: FloatArray
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    # Hermite segment coefficients: p = p0 + v0 tau + c2 tau^2 + c3 tau^3, shape (K-1, J).
    _c2: FloatArray = field(init=False, repr=False)
    _c3: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        names = _check_joint_names(owner, self.joint_names)
        time = _float_array(owner, "time", self.time, "s")
        if time.ndim != 1 or time.size < 2:
            raise ExcitationError(
                f"{owner}.time has shape {time.shape}; it must be 1-D with at least 2 points"
            )
        steps = np.diff(time)
        bad = np.flatnonzero(steps <= 0.0)
        if bad.size:
            k = int(bad[0]) + 1
            raise ExcitationError(
                f"{owner}.time[{k}] = {float(time[k])!r} s is not after time[{k - 1}] = "
                f"{float(time[k - 1])!r} s; point times must be strictly increasing"
            )
        shape = (time.size, len(names))
        arrays: dict[str, FloatArray] = {}
        for name, unit in (("position", "m"), ("velocity", "m/s"), ("acceleration", "m/s^2")):
            arr = _float_array(owner, name, getattr(self, name), unit)
            if arr.shape != shape:
                raise ExcitationError(
                    f"{owner}.{name} has shape {arr.shape}; it must be (K, J) = {shape}: one "
                    "row per point time, one column per joint of joint_names"
                )
            arrays[name] = arr
        p, v = arrays["position"], arrays["velocity"]
        h = steps[:, None]
        slope = (p[1:] - p[:-1]) / h
        c2 = (3.0 * slope - 2.0 * v[:-1] - v[1:]) / h
        c3 = (v[:-1] + v[1:] - 2.0 * slope) / (h * h)
        for name, arr in (("time", time), *arrays.items(), ("_c2", c2), ("_c3", c3)):
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "joint_names", names)

    # -- basic properties -----------------------------------------------------

    @property
    def start_time(self) -> float:
        """Time (s) of the first point."""
        return float(self.time[0])

    @property
    def end_time(self) -> float:
        """Time (s) of the last point, when the motion ends."""
        return float(self.time[-1])

    @property
    def duration(self) -> float:
        """end_time - start_time (s)."""
        return self.end_time - self.start_time

    def joint_index(self, name: str) -> int:
        """Column of joint ``name`` in the (K, J) arrays."""
        if name not in self.joint_names:
            raise ExcitationError(
                f"{type(self).__name__}: joint {name!r} is unknown; the joints are "
                f"{self.joint_names}"
            )
        return self.joint_names.index(name)

    # -- reconstruction -------------------------------------------------------

    def evaluate(self, t: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(position, velocity, acceleration) at times ``t`` (s), each of shape (N, J).

        ``t`` is a scalar (N = 1) or 1-D. Cubic Hermite on [start_time, end_time],
        right-continuous at interior points (the segment that starts there); at
        end_time exactly, the last point itself; outside, held with zero velocity and
        acceleration.
        """
        owner = f"{type(self).__name__}.evaluate"
        tt = _float_array(owner, "t", t, "s")
        if tt.ndim > 1:
            raise ExcitationError(f"{owner}: t has shape {tt.shape}; it must be a scalar or 1-D")
        tt = tt.reshape(-1)
        time = self.time
        k = np.clip(np.searchsorted(time, tt, side="right") - 1, 0, time.size - 2)
        tau = (tt - time[k])[:, None]
        p0, v0 = self.position[k], self.velocity[k]
        c2, c3 = self._c2[k], self._c3[k]
        pos: FloatArray = p0 + tau * (v0 + tau * (c2 + tau * c3))
        vel: FloatArray = v0 + tau * (2.0 * c2 + 3.0 * tau * c3)
        acc: FloatArray = 2.0 * c2 + 6.0 * tau * c3
        pos[tt < time[0]] = self.position[0]
        pos[tt >= time[-1]] = self.position[-1]
        held = (tt < time[0]) | (tt > time[-1])
        vel[held] = 0.0
        acc[held] = 0.0
        at_end = tt == time[-1]
        vel[at_end] = self.velocity[-1]
        acc[at_end] = self.acceleration[-1]
        return pos, vel, acc

    # -- peaks (analytic on the Hermite segments) -----------------------------

    def peak_speed(self) -> FloatArray:
        """Largest |velocity| (m/s) of the reconstruction, per joint (J,)."""
        h = np.diff(self.time)[:, None]
        v0, c2, c3 = self.velocity[:-1], self._c2, self._c3
        v_end = v0 + h * (2.0 * c2 + 3.0 * h * c3)
        # Interior extremum of the quadratic velocity: dv/dtau = 2 c2 + 6 c3 tau = 0.
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(c3 != 0.0, -c2 / (3.0 * c3), -1.0)
        inside = (tau > 0.0) & (tau < h)
        tau = np.where(inside, tau, 0.0)
        v_mid = np.where(inside, v0 + tau * (2.0 * c2 + 3.0 * tau * c3), 0.0)
        peak: FloatArray = np.max(np.abs(np.concatenate([v0, v_end, v_mid])), axis=0)
        return peak

    def peak_acceleration(self) -> FloatArray:
        """Largest |acceleration| (m/s^2) of the reconstruction, per joint (J,).

        Acceleration is linear within a segment, so the peak is at a segment end.
        """
        h = np.diff(self.time)[:, None]
        a0 = 2.0 * self._c2
        a1 = a0 + 6.0 * h * self._c3
        peak: FloatArray = np.max(np.abs(np.concatenate([a0, a1])), axis=0)
        return peak

    def peak_jerk(self) -> FloatArray:
        """Largest |jerk| (m/s^3) of the reconstruction (constant per segment), per joint."""
        peak: FloatArray = np.max(np.abs(6.0 * self._c3), axis=0)
        return peak


# --------------------------------------------------------------------- builders


def _merge_times(times: FloatArray) -> FloatArray:
    """Sorted unique times; runs closer than TIME_RESOLUTION become their latest time."""
    ts = np.sort(times)
    gap = np.diff(ts) > TIME_RESOLUTION
    last_of_run = np.append(gap, True)
    merged: FloatArray = ts[last_of_run]
    return merged


def _is_list(value: object, length: int | None = None) -> bool:
    """A sequence other than a string (of ``length`` items, if given)."""
    if not isinstance(value, Sequence) or isinstance(value, (str, bytes)):
        return False
    return length is None or len(value) == length


def plan_moves(
    joint_names: Sequence[str],
    moves: Sequence[Sequence[AxisMove]],
    start_positions: Sequence[float],
) -> StageTrajectory:
    """Trajectory of joints that each run their own list of consecutive moves from t = 0.

    ``moves[j]`` are the moves of ``joint_names[j]``, one after the other (each starts
    where and when the previous one, dwells included, ends); ``start_positions[j]`` (m)
    is where joint j starts. A joint that finishes early (or has no moves) holds its
    position. The points are the union of all joints' breakpoints (merged within 1 ns),
    each joint's state there taken from its own exact piecewise polynomial, so the
    Hermite reconstruction of every joint is its exact profile. The trajectory ends
    when the last joint's last move (dwell_after included) ends.
    """
    owner = "plan_moves"
    names = _check_joint_names(owner, joint_names)
    if not _is_list(moves, len(names)):
        count = len(moves) if isinstance(moves, Sequence) else type(moves).__name__
        raise ExcitationError(
            f"{owner}: moves has {count} entries for the {len(names)} joints {names}; it must "
            "hold one list of AxisMove per joint"
        )
    if not _is_list(start_positions, len(names)):
        raise ExcitationError(
            f"{owner}: start_positions = {start_positions!r} is invalid; it must hold one "
            f"position (m) per joint of {names}"
        )
    profiles: list[list[Breakpoint]] = []
    for j, (name, joint_moves, start) in enumerate(zip(names, moves, start_positions, strict=True)):
        p = check_real(owner, f"start_positions[{j}]", start, "m")
        t = 0.0
        points = [Breakpoint(t, p, 0.0, 0.0, 0.0)]
        if not _is_list(joint_moves):
            raise ExcitationError(
                f"{owner}: moves[{j}] (joint {name!r}) = {joint_moves!r} is invalid; it must "
                "be a list of AxisMove"
            )
        for i, move in enumerate(joint_moves):
            if not isinstance(move, AxisMove):
                raise ExcitationError(
                    f"{owner}: moves[{j}][{i}] (joint {name!r}) = {move!r} is invalid; it must "
                    "be an AxisMove"
                )
            new = move.breakpoints(t, p)
            # The previous end (at rest, a = j = 0) and this start are the same instant.
            points[-1:] = new
            t, p = new[-1].time, new[-1].position
        profiles.append(points)
    all_times = np.array([b.time for points in profiles for b in points])
    times = _merge_times(all_times)
    if times.size < 2:
        raise ExcitationError(
            f"{owner}: no joint of {names} has a move; give at least one AxisMove"
        )
    shape = (times.size, len(names))
    pos, vel, acc = np.empty(shape), np.empty(shape), np.empty(shape)
    for j, points in enumerate(profiles):
        pos[:, j], vel[:, j], acc[:, j] = _breakpoint_state(points, times)
    return StageTrajectory(names, times, pos, vel, acc)


def raster_scan(
    scan: AxisMove,
    step: AxisMove,
    lines: int,
    start_positions: Sequence[float] = (0.0, 0.0),
    joint_names: Sequence[str] = STAGE_JOINTS,
) -> StageTrajectory:
    """Raster: ``lines`` strokes of the scan axis, the step axis moving between lines.

    ``joint_names[0]`` scans, ``joint_names[1]`` steps. Line k (k = 0..lines-1) is
    ``scan`` with the stroke's sign alternating (+, -, +, ... relative to
    ``scan.stroke``); ``scan.dwell_before`` delays the first line only and
    ``scan.dwell_after`` is the dwell after every line but the last. During each dwell
    the step axis makes the ``step`` move, starting ``step.dwell_before`` after the line
    ends (a settling time); ``step.dwell_after`` must be 0, and the step with its settle
    time must fit in the dwell.
    """
    owner = "raster_scan"
    if isinstance(lines, bool) or not isinstance(lines, (int, np.integer)) or lines < 1:
        raise ExcitationError(f"{owner}: lines = {lines!r} is invalid; it must be an integer >= 1")
    if not isinstance(scan, AxisMove) or not isinstance(step, AxisMove):
        raise ExcitationError(f"{owner}: scan and step must be AxisMove; got {scan!r}, {step!r}")
    if step.dwell_after != 0.0:
        raise ExcitationError(
            f"{owner}: step.dwell_after = {step.dwell_after!r} s is invalid; it must be 0 "
            "(the step axis waits for the next line by itself)"
        )
    needed = float(step.dwell_before) + step.motion_time
    if lines > 1 and needed > float(scan.dwell_after) * (1.0 + _FEASIBILITY_RTOL):
        raise ExcitationError(
            f"{owner}: scan.dwell_after = {scan.dwell_after!r} s is too short; the step move "
            f"needs step.dwell_before + its motion time = {needed:.6g} s between lines, so "
            f"scan.dwell_after must be >= {needed:.6g} s"
        )
    scan_moves: list[AxisMove] = []
    step_moves: list[AxisMove] = []
    t_scan = 0.0  # end of the scan axis' moves so far
    t_step = 0.0  # end of the step axis' moves so far
    for k in range(int(lines)):
        last = k == lines - 1
        line = dataclasses.replace(
            scan,
            stroke=scan.stroke if k % 2 == 0 else -scan.stroke,
            dwell_before=scan.dwell_before if k == 0 else 0.0,
            dwell_after=0.0 if last else scan.dwell_after,
        )
        line_end = t_scan + float(line.dwell_before) + line.motion_time
        t_scan += line.duration
        scan_moves.append(line)
        if not last:
            wait = line_end + float(step.dwell_before) - t_step
            wait = 0.0 if wait < TIME_RESOLUTION else wait
            move = dataclasses.replace(step, dwell_before=wait)
            t_step += move.duration
            step_moves.append(move)
    return plan_moves(joint_names, [scan_moves, step_moves], start_positions)


def sine_hermite_error_bound(amplitude: float, omega: float, step: float) -> float:
    """Bound (m) on |position error| of the Hermite rule for A sin(w t + phi) sampled
    every ``step`` s: |A| w^4 step^4 / 384 (the cubic-Hermite remainder)."""
    return abs(float(amplitude)) * float(omega) ** 4 * float(step) ** 4 / 384.0


def sine_trajectory(
    joint_name: str,
    amplitude: float,
    omega: float,
    phase: float,
    duration: float,
    step: float = 0.001,
    *,
    offset: float = 0.0,
) -> StageTrajectory:
    """x(t) = offset + A sin(w t + phi) on [0, duration], exact p, v, a at the points.

    ``amplitude`` A (m) > 0, ``omega`` w (rad/s) > 0, ``phase`` phi (rad), ``duration``
    (s). Points are equally spaced at duration / ceil(duration / step) <= ``step`` (s),
    the first at 0 and the last at ``duration``. The Hermite reconstruction between
    points is within :func:`sine_hermite_error_bound`. Outside [0, duration] the
    trajectory holds (at rest), so a sine not starting or ending at rest jumps in velocity
    there.
    """
    owner = "sine_trajectory"
    names = _check_joint_names(owner, (joint_name,))
    amp = check_real(owner, "amplitude", amplitude, "m", minimum=0.0)
    w = check_real(owner, "omega", omega, "rad/s", minimum=0.0)
    phi = check_real(owner, "phase", phase, "rad")
    off = check_real(owner, "offset", offset, "m")
    dur = check_real(owner, "duration", duration, "s", minimum=TIME_RESOLUTION, strict=False)
    dt = check_real(owner, "step", step, "s", minimum=TIME_RESOLUTION, strict=False)
    n = max(1, math.ceil(dur / dt - 1e-9))
    if n + 1 > _MAX_SINE_POINTS:
        raise ExcitationError(
            f"{owner}: duration / step = {dur!r} / {dt!r} gives {n + 1} points; it must give "
            f"at most {_MAX_SINE_POINTS} (raise step or shorten duration)"
        )
    t = np.linspace(0.0, dur, n + 1)
    theta = w * t + phi
    s, c = np.sin(theta), np.cos(theta)
    pos = (off + amp * s)[:, None]
    vel = (amp * w * c)[:, None]
    acc = (-amp * w * w * s)[:, None]
    return StageTrajectory(names, t, pos, vel, acc)
