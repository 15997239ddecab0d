"""Pneumatic isolation table (rigid body, 6 DOF) loaded by masses moving on it (seed 001).

Coordinates (REP-103, table body axes at the centre of gravity G; x along the 2 m length,
y along the width, z up): ``x = [X, Y, Z, roll, pitch, yaw]``, the translation of G (m) and
the small rotation vector of the table (rad), measured from the unstretched isolators.

Derivation (Newton-Euler, redone because the seed's appendix is OCR-damaged). A point mass
m at body position d(t) (prescribed with d', d'' in the table frame) has, to first order in
the table motion (R = I + [theta]x, omega = theta', alpha = theta''), the inertial acceleration

    a = X'' + d'' + theta x d'' + 2 theta' x d' + theta'' x d          (seed eq. 6)

(the centripetal omega x (omega x d) is second order). The table exerts F = m (a + g z) on
it and takes -F at R d, so about G it takes the moment -(d + theta x d) x F. Isolator i at
body point p_i is a spring/damper along each world axis on the displacement X + theta x p_i
of its attachment (stiffness diag(k_h, k_h, k_v)). Collecting terms gives

    M(t) x'' + C(t) x' + K(t) x = F(t)

with, per mass (S(v) the cross-product matrix):
    M_tt += m I, M_tr += -m S(d), M_rt += m S(d), M_rr += -m S(d) S(d)
    C_tr += -2m S(d'), C_rr += -2m S(d) S(d')
    K_tr += -m S(d''), K_rr += -m S(d) S(d'') + m S(d'' + g z) S(d)
    F_t  += -m (d'' + g z), F_r += -m d x (d'' + g z)
and per isolator the usual B_i^T K_i B_i with B_i = [I, -S(p_i)].

Geometric stiffness of the isolator preload: the vertical spring forces that carry the
weight W keep their direction while their attachment points rotate, which adds the moment
(theta x p_i) x f_i. Linearised about the static balance at the current mass positions it
is -(sum_i f_i p_i^T ... ) = -P z^T + P_z I, with P the first moments of the preloads (fixed
by statics: the mass weights' moments in x, y; W times the isolator height in z). Together
with the masses' weight terms this is symmetric, -g (W/g h_s + sum m_j h_j) on roll and pitch:
the inverted-pendulum effect of weights above the isolator plane. The seed's 3-DOF eq. 14
leaves the preload term out (it only has -m g h); ``preload_stiffness=False`` reproduces it.

Seed discrepancies found in the re-derivation (tested): in eq. 14, K23 must be m q'' (printed
m q'); in eq. 13 the damping term reads 2c(L^2 theta' ...) (printed L theta'); eq. 8 carries
-2 q' theta' - q theta'' that belong to eq. 9 only (eq. 14 is right without them); the
appendix's state vector lists five coordinates for 6x6 matrices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vib_twin.models.compiled import kernel
from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.errors import ModelError
from vib_twin.models.linear import FloatArray, frequency_response
from vib_twin.models.modes import Mode, modal_analysis, restoring_modes

DOF_NAMES = ("table_x", "table_y", "table_z", "table_roll", "table_pitch", "table_yaw")
# the parameters that give each DOF its stiffness (a modal analysis names them if it has none)
_TILT = (
    "isolator_stiffness and the isolators' spread (isolator_x, isolator_y) against the "
    "preload that tips the table (table_mass, the stage's masses, isolator_z, preload_stiffness)"
)
STIFFNESS_OF = {
    "table_x": "isolator_stiffness",
    "table_y": "isolator_stiffness",
    "table_z": "isolator_stiffness",
    "table_roll": _TILT,
    "table_pitch": _TILT,
    "table_yaw": "isolator_stiffness and the isolators' spread (isolator_x, isolator_y)",
}
Z_AXIS = np.array([0.0, 0.0, 1.0])


def skew(v: FloatArray) -> FloatArray:
    """Cross-product matrices S(v) w = v x w for vectors stacked on the last axis."""
    v = np.asarray(v, dtype=float)
    s = np.zeros((*v.shape[:-1], 3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


@dataclass(frozen=True)
class Isolator:
    """One air spring: attachment in the table frame (m), stiffness and damping per axis."""

    x: float
    y: float
    z: float
    horizontal_stiffness: float
    horizontal_damping: float
    vertical_stiffness: float
    vertical_damping: float

    @property
    def position(self) -> FloatArray:
        return np.array([self.x, self.y, self.z])

    @property
    def stiffness(self) -> FloatArray:
        k = self.horizontal_stiffness
        return np.diag([k, k, self.vertical_stiffness])

    @property
    def damping(self) -> FloatArray:
        c = self.horizontal_damping
        return np.diag([c, c, self.vertical_damping])


@dataclass(frozen=True)
class MovingMass:
    """A point mass on the stage: its x and y follow stage joints (or stay fixed), at
    constant height above G. ``x_joint``/``y_joint`` name the joints; None = fixed at
    ``x``/``y`` (m, table frame)."""

    name: str
    mass: float
    height: float
    x_joint: str | None = None
    y_joint: str | None = None
    x: float = 0.0
    y: float = 0.0


@dataclass(frozen=True)
class IsolationTableParameters:
    table_mass: float
    table_inertia: tuple[float, float, float]  # principal, about G along x, y, z (kg m^2)
    isolators: tuple[Isolator, ...]
    masses: tuple[MovingMass, ...] = ()
    gravity: float = STANDARD_GRAVITY
    preload_stiffness: bool = True

    def __post_init__(self) -> None:
        if not np.isfinite(self.table_mass) or self.table_mass <= 0:
            raise ModelError(f"table_mass = {self.table_mass!r} kg; it must be positive")
        if len(self.table_inertia) != 3 or any(
            not np.isfinite(i) or i <= 0 for i in self.table_inertia
        ):
            raise ModelError(
                f"table_inertia = {self.table_inertia!r} kg*m^2; three positive principal "
                "moments are needed"
            )
        a, b, c = sorted(self.table_inertia)
        if c > a + b * (1 + 1e-9):
            raise ModelError(
                f"table_inertia = {self.table_inertia!r} violates the triangle inequality "
                "(no rigid body has it)"
            )
        if len(self.isolators) < 3:
            raise ModelError(f"{len(self.isolators)} isolators; at least 3 are needed")
        for i, iso in enumerate(self.isolators, start=1):
            for name in ("horizontal_stiffness", "vertical_stiffness"):
                value = getattr(iso, name)
                if not np.isfinite(value) or value <= 0:
                    raise ModelError(f"isolator {i}: {name} = {value!r}; it must be positive")
            for name in ("horizontal_damping", "vertical_damping"):
                value = getattr(iso, name)
                if not np.isfinite(value) or value < 0:
                    raise ModelError(f"isolator {i}: {name} = {value!r}; it must be >= 0")
        for m in self.masses:
            if not np.isfinite(m.mass) or m.mass <= 0:
                raise ModelError(f"moving mass {m.name}: mass = {m.mass!r} kg; must be > 0")
        if len({m.name for m in self.masses}) != len(self.masses):
            raise ModelError("moving masses need unique names")

    @property
    def total_mass(self) -> float:
        return self.table_mass + sum(m.mass for m in self.masses)


def box_inertia(mass: float, length: float, width: float, thickness: float) -> tuple[float, ...]:
    """Principal inertias of a uniform box about its centre (x along length)."""
    return (
        mass * (width**2 + thickness**2) / 12,
        mass * (length**2 + thickness**2) / 12,
        mass * (length**2 + width**2) / 12,
    )


@dataclass(frozen=True)
class MassMotion:
    """Body-frame position, velocity, acceleration of every moving mass: (N, masses, 3)."""

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


# The kernels' model: inertia, isolator damping and stiffness (6, 6), the moving masses (J,),
# [table weight, g, preload moment about z, 1 if preload stiffness else 0]
Table = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
# Steps split at knots: first piece and piece count of each step, then each piece's length
# and the mass motion at its start, middle and left limit at its end
Pieces = tuple[NDArray[np.int64], NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray]

# Stage motion source: times -> joint positions, velocities, accelerations (N, joints)
StageEvaluator = Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]


@dataclass(frozen=True)
class TableResponse:
    time: FloatArray
    position: FloatArray  # (N, 6) relative to the initial static equilibrium
    velocity: FloatArray
    acceleration: FloatArray
    equilibrium: FloatArray  # (6,) initial equilibrium, from the unstretched isolators


class IsolationTableModel:
    """Matrices, static equilibrium, modes, transmissibility and time simulation."""

    dof_names = DOF_NAMES

    def __init__(self, parameters: IsolationTableParameters, joint_names: tuple[str, ...]):
        self.parameters = parameters
        self.joint_names = joint_names
        p = parameters
        for m in p.masses:
            for joint in (m.x_joint, m.y_joint):
                if joint is not None and joint not in joint_names:
                    raise ModelError(
                        f"moving mass {m.name}: joint {joint!r} is not a stage joint; "
                        f"valid: {', '.join(joint_names)}"
                    )
        self.inertia = np.zeros((6, 6))
        self.inertia[:3, :3] = p.table_mass * np.eye(3)
        self.inertia[3:, 3:] = np.diag(p.table_inertia)
        self.isolator_stiffness = np.zeros((6, 6))
        self.isolator_damping = np.zeros((6, 6))
        self.floor_stiffness = np.zeros((6, 3))  # generalised force per floor displacement
        self.floor_damping = np.zeros((6, 3))
        for iso in p.isolators:
            b = np.hstack([np.eye(3), -skew(iso.position)])
            self.isolator_stiffness += b.T @ iso.stiffness @ b
            self.isolator_damping += b.T @ iso.damping @ b
            self.floor_stiffness += b.T @ iso.stiffness
            self.floor_damping += b.T @ iso.damping
        heights = np.array([iso.z for iso in p.isolators])
        # z first moment of the preloads: W times the isolator height (equal heights; for
        # unequal heights the load share of each is taken as equal, a small error)
        self._preload_height = float(heights.mean())

    def mass_motion(self, stage: StageEvaluator, time: FloatArray) -> MassMotion:
        """Positions, velocities, accelerations of the masses from the stage joints."""
        q, qd, qdd = stage(np.asarray(time, dtype=float))
        n = q.shape[0]
        masses = self.parameters.masses
        pos = np.zeros((n, len(masses), 3))
        vel = np.zeros_like(pos)
        acc = np.zeros_like(pos)
        index = {name: i for i, name in enumerate(self.joint_names)}
        for j, m in enumerate(masses):
            pos[:, j, 2] = m.height
            for axis, joint, fixed in ((0, m.x_joint, m.x), (1, m.y_joint, m.y)):
                if joint is None:
                    pos[:, j, axis] = fixed
                else:
                    k = index[joint]
                    pos[:, j, axis] = q[:, k]
                    vel[:, j, axis] = qd[:, k]
                    acc[:, j, axis] = qdd[:, k]
        return MassMotion(pos, vel, acc)

    def matrices(self, motion: MassMotion) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """M, C, K (N, 6, 6) and F (N, 6) at every sample of the mass motion."""
        p = self.parameters
        n = motion.position.shape[0]
        g = p.gravity
        mass = np.broadcast_to(self.inertia, (n, 6, 6)).copy()
        damping = np.broadcast_to(self.isolator_damping, (n, 6, 6)).copy()
        stiffness = np.broadcast_to(self.isolator_stiffness, (n, 6, 6)).copy()
        force = np.zeros((n, 6))
        force[:, 2] = -p.table_mass * g
        eye = np.eye(3)
        first_moment = np.zeros((n, 3))  # sum of m g d: the mass weights' first moment
        for j, m in enumerate(p.masses):
            d = motion.position[:, j]
            v = motion.velocity[:, j]
            a = motion.acceleration[:, j]
            sd, sv, sa = skew(d), skew(v), skew(a)
            load = a + g * Z_AXIS  # d'' + g z
            mass[:, :3, :3] += m.mass * eye
            mass[:, :3, 3:] += -m.mass * sd
            mass[:, 3:, :3] += m.mass * sd
            mass[:, 3:, 3:] += -m.mass * sd @ sd
            damping[:, :3, 3:] += -2 * m.mass * sv
            damping[:, 3:, 3:] += -2 * m.mass * sd @ sv
            stiffness[:, :3, 3:] += -m.mass * sa
            stiffness[:, 3:, 3:] += -m.mass * sd @ sa + m.mass * skew(load) @ sd
            force[:, :3] += -m.mass * load
            force[:, 3:] += -m.mass * np.cross(d, load)
            first_moment += m.mass * g * d
        if p.preload_stiffness:
            moments = np.zeros((n, 3))
            moments[:, :2] = first_moment[:, :2]
            moments[:, 2] = p.total_mass * g * self._preload_height
            # -P z^T + P_z I: isolator preload whose line of action turns with the table
            stiffness[:, 3:, 3:] += -moments[:, :, None] * Z_AXIS[None, None, :]
            stiffness[:, 3:, 3:] += moments[:, 2, None, None] * eye
        return mass, damping, stiffness, force

    def static_equilibrium(self, motion: MassMotion, index: int = 0) -> FloatArray:
        """Table pose at rest with the masses held still where they are at ``index``."""
        still = MassMotion(
            motion.position[index : index + 1],
            np.zeros_like(motion.velocity[index : index + 1]),
            np.zeros_like(motion.acceleration[index : index + 1]),
        )
        _, _, k, f = self.matrices(still)
        x: FloatArray = np.linalg.solve(k[0], f[0])
        return x

    def stopped_matrices(
        self, stage_positions: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """M, C, K with the stage stopped at ``stage_positions`` (one per joint)."""
        q = np.asarray(stage_positions, dtype=float)[None, :]
        zero = np.zeros_like(q)

        def still(t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
            return q, zero, zero

        m, c, k, _ = self.matrices(self.mass_motion(still, np.zeros(1)))
        return m[0], c[0], k[0]

    def check_stable(self, stage_positions: FloatArray) -> None:
        """The table stands on its isolators with the stage at ``stage_positions``: every
        mode has a restoring stiffness (the preload does not tip it), else a ModelError
        naming the parameters to change."""
        m, _, k = self.stopped_matrices(stage_positions)
        restoring_modes(m, k, self.dof_names, STIFFNESS_OF)

    def modes(self, stage_positions: FloatArray) -> list[Mode]:
        """The six rigid-body modes of the table once the stage has stopped."""
        m, c, k = self.stopped_matrices(stage_positions)
        return modal_analysis(m, c, k, self.dof_names, STIFFNESS_OF)

    def transmissibility(
        self, frequency_hz: FloatArray, stage_positions: FloatArray
    ) -> NDArray[np.complex128]:
        """Table motion per unit floor displacement (x, y, z): shape (F, 6, 3)."""
        m, c, k = self.stopped_matrices(stage_positions)
        return frequency_response(m, c, k, self.floor_damping, self.floor_stiffness, frequency_hz)

    def simulation(
        self, stage: StageEvaluator, dt: float, steps: int, breaks: FloatArray | None = None
    ) -> TableSimulation:
        return TableSimulation(self, stage, dt, steps, breaks)

    def simulate(
        self,
        stage: StageEvaluator,
        dt: float,
        duration: float,
        breaks: FloatArray | None = None,
    ) -> TableResponse:
        """Response from static equilibrium (stage at its start) over ``duration``;
        ``breaks`` are the times where the stage acceleration may jump (its knots)."""
        steps = int(round(duration / dt))
        sim = self.simulation(stage, dt, steps, breaks)
        pos, vel, acc = sim.run()
        return TableResponse(sim.time, pos, vel, acc, sim.equilibrium)


class TableSimulation:
    """Fixed-step classical Runge-Kutta (RK4) on the time-varying linear equations.

    The coefficients depend only on the prescribed stage motion: the masses' positions,
    velocities and accelerations are evaluated vectorised, block by block, at every sample
    and mid-step time; a compiled kernel (:func:`_table_steps`) then assembles M, C, K, F at
    those times (the formulas of :meth:`IsolationTableModel.matrices`), factors M (Cholesky:
    it is the symmetric positive-definite inertia) and takes the RK4 steps. Memory does not
    grow with the run's length. The live node steps one sample per call and the offline run
    a block per call through the same kernel: the same bits.
    Step choice: the table modes are 2-6 Hz, so omega dt < 0.04 at 1 kHz and RK4's error
    (~(omega dt)^4) is far below the micrometre band; the convergence test shows it.
    Knots: the stage profile is piecewise cubic, so its acceleration (the load) jumps at
    the ``breaks``. RK4 is fourth order only on smooth coefficients: a step over a knot, or
    one ending on it with the value after the jump, makes an O(h) error per knot, which
    made the whole run first order. A step that holds a knot is therefore split there into
    RK4 substeps on each smooth piece, each ending on the left limit of the motion.
    """

    BLOCK = 4096  # steps whose mass motion is evaluated at once: memory stays flat

    def __init__(
        self,
        model: IsolationTableModel,
        stage: StageEvaluator,
        dt: float,
        steps: int,
        breaks: FloatArray | None = None,
    ) -> None:
        if not np.isfinite(dt) or dt <= 0:
            raise ModelError(f"time step dt = {dt!r} s; it must be positive")
        self.model = model
        self.stage = stage
        self.dt = dt
        self.steps = steps
        self.time = np.arange(steps + 1, dtype=np.float64) * dt
        knots = np.unique(np.asarray([] if breaks is None else breaks, dtype=np.float64))
        if not np.all(np.isfinite(knots)):
            raise ModelError(f"breaks = {knots.tolist()!r} s; they must be finite times")
        self.breaks = knots[(knots > 0.0) & (knots <= self.time[-1])]
        start = model.mass_motion(stage, self.time[:1])
        self.equilibrium = model.static_equilibrium(start, 0)
        self.k = 0
        self.x = np.zeros(6)  # relative to the equilibrium
        self.v = np.zeros(6)
        p = model.parameters
        self._table: Table = (
            model.inertia,
            model.isolator_damping,
            model.isolator_stiffness,
            np.array([m.mass for m in p.masses], dtype=np.float64),
            np.array(
                [
                    p.table_mass * p.gravity,
                    p.gravity,
                    p.total_mass * p.gravity * model._preload_height,
                    1.0 if p.preload_stiffness else 0.0,
                ]
            ),
        )
        self._block = -1
        self._load(0)

    def _motion_at(self, times: FloatArray) -> FloatArray:
        """(N, 3, masses, 3): d, d', d'' of every mass at ``times``."""
        motion = self.model.mass_motion(self.stage, times)
        return np.stack([motion.position, motion.velocity, motion.acceleration], axis=1)

    def _load(self, block: int) -> None:
        """Mass motion of steps [block*BLOCK, (block+1)*BLOCK]: samples, mid-steps and the
        pieces of the steps that hold a knot."""
        first = block * self.BLOCK
        last = min(first + self.BLOCK, self.steps)
        samples = np.arange(first, last + 1, dtype=np.float64) * self.dt
        mids = (np.arange(first, max(last, first + 1), dtype=np.float64) + 0.5) * self.dt
        # a knot within 1e-9 dt of a sample is on it: the sample takes the value after the
        # jump (the stage is right-continuous), the step ending there its left limit
        snap = 1e-9 * self.dt
        on_grid = np.rint(self.breaks / self.dt)
        on_sample = np.abs(self.breaks - on_grid * self.dt) <= snap
        for knot, index in zip(self.breaks[on_sample], on_grid[on_sample].astype(int), strict=True):
            if first <= index <= last:
                samples[index - first] = max(samples[index - first], knot)
        at = self._motion_at(samples)
        half = self._motion_at(mids)
        # pieces of the steps with a knot inside or at their end: (step, start, end) times
        piece_step: list[int] = []
        piece_times: list[tuple[float, float]] = []
        piece_first = np.zeros(max(last - first, 1), dtype=np.int64)
        piece_count = np.zeros(max(last - first, 1), dtype=np.int64)
        ends_of_steps = np.arange(first + 1, last + 1, dtype=np.float64) * self.dt
        # steps (t0, t1 + snap] that hold a knot: only these are looked at one by one
        hit = np.searchsorted(self.breaks, ends_of_steps + snap, side="right") - np.searchsorted(
            self.breaks, samples[:-1] + snap, side="right"
        )
        for i in np.flatnonzero(hit > 0).tolist():
            t0, t1 = samples[i], ends_of_steps[i]
            inside = self.breaks[(self.breaks > t0 + snap) & (self.breaks < t1 - snap)]
            at_end = self.breaks[np.abs(self.breaks - t1) <= snap]
            if inside.size == 0 and at_end.size == 0:
                continue
            end = float(at_end[0]) if at_end.size else t1
            bounds = [float(t0), *inside.tolist(), end]
            piece_first[i] = len(piece_step)
            piece_count[i] = len(bounds) - 1
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                piece_step.append(i)
                piece_times.append((a, b))
        pieces = np.array(piece_times, dtype=np.float64).reshape(-1, 2)
        starts, ends = pieces[:, 0], pieces[:, 1]
        self._motion: tuple[FloatArray, FloatArray] = (at, half)
        self._pieces: Pieces = (
            piece_first,
            piece_count,
            ends - starts,
            self._motion_at(starts),
            self._motion_at((starts + ends) / 2),
            self._motion_at(np.nextafter(ends, -np.inf)),  # left limit: before the jump
        )
        self._first = first
        self._block = block

    def _local(self, k: int) -> int:
        """Index of step k in the loaded block, loading the block that holds it."""
        block = min(k, max(self.steps - 1, 0)) // self.BLOCK
        if block != self._block:
            self._load(block)
        return k - self._first

    def _steps(self, count: int) -> FloatArray:
        """Take ``count`` steps inside the loaded block from sample k; returns the rows
        [x, v, a] of the samples passed (count + 1, 18), the first the current one."""
        out = np.empty((count + 1, 18))
        local = self._local(self.k)  # first: it may load the block whose motion is passed
        _table_steps(
            self._table, self.equilibrium, *self._motion, self._pieces, local, count, self.dt,
            self.x, self.v, out,
        )  # fmt: skip
        self.k += count
        return out

    def advance(self) -> None:
        """One RK4 step from sample k to k + 1."""
        if self.k >= self.steps:
            raise ModelError(f"simulation has only {self.steps} steps")
        self._steps(1)

    def run(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Positions, velocities, accelerations at every sample from here to the end."""
        rows = np.empty((self.steps + 1 - self.k, 18))
        done = 0
        while self.k < self.steps:
            self._local(self.k)
            count = min(self._first + self.BLOCK, self.steps) - self.k
            rows[done : done + count + 1] = self._steps(count)
            done += count
        if done == 0:
            rows[0] = np.concatenate(self.outputs())
        return rows[:, :6], rows[:, 6:12], rows[:, 12:]

    def outputs(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position and velocity (relative to the initial equilibrium) and acceleration."""
        row = self._steps(0)[0]
        return row[:6].copy(), row[6:12].copy(), row[12:].copy()


@kernel
def _assemble(
    table: Table,
    motion: FloatArray,
    index: int,
    mass: FloatArray,
    damping: FloatArray,
    stiffness: FloatArray,
    force: FloatArray,
    scratch: FloatArray,
) -> None:
    """M, C, K, F at one time from the masses' d, d', d'' (``motion[index]``: (3, J, 3)): the
    terms of :meth:`IsolationTableModel.matrices`, written out, then M factored (Cholesky, in
    place: lower triangle). ``scratch`` (4, 3, 3) holds S(d), S(d'), S(d''), S(d'' + g z)."""
    inertia, isolator_damping, isolator_stiffness, masses, scalars = table
    table_weight, g, preload_moment_z, preload = scalars[0], scalars[1], scalars[2], scalars[3]
    mass[:, :] = inertia
    damping[:, :] = isolator_damping
    stiffness[:, :] = isolator_stiffness
    force[:] = 0.0
    force[2] = -table_weight
    moment_x = 0.0
    moment_y = 0.0
    for j in range(masses.shape[0]):
        m = masses[j]
        for kind in range(3):
            _skew_into(motion[index, kind, j, 0], motion[index, kind, j, 1],
                       motion[index, kind, j, 2], scratch, kind)  # fmt: skip
        dx, dy, dz = motion[index, 0, j, 0], motion[index, 0, j, 1], motion[index, 0, j, 2]
        lx, ly, lz = motion[index, 2, j, 0], motion[index, 2, j, 1], motion[index, 2, j, 2] + g
        _skew_into(lx, ly, lz, scratch, 3)
        for r in range(3):
            mass[r, r] += m
            for c in range(3):
                mass[r, 3 + c] -= m * scratch[0, r, c]
                mass[3 + r, c] += m * scratch[0, r, c]
                damping[r, 3 + c] -= 2.0 * m * scratch[1, r, c]
                stiffness[r, 3 + c] -= m * scratch[2, r, c]
                dd = 0.0
                dv = 0.0
                da = 0.0
                ld = 0.0
                for i in range(3):
                    dd += scratch[0, r, i] * scratch[0, i, c]
                    dv += scratch[0, r, i] * scratch[1, i, c]
                    da += scratch[0, r, i] * scratch[2, i, c]
                    ld += scratch[3, r, i] * scratch[0, i, c]
                mass[3 + r, 3 + c] -= m * dd
                damping[3 + r, 3 + c] -= 2.0 * m * dv
                stiffness[3 + r, 3 + c] += -m * da + m * ld
        force[0] -= m * lx
        force[1] -= m * ly
        force[2] -= m * lz
        force[3] -= m * (dy * lz - dz * ly)
        force[4] -= m * (dz * lx - dx * lz)
        force[5] -= m * (dx * ly - dy * lx)
        moment_x += m * g * dx
        moment_y += m * g * dy
    if preload != 0.0:
        # -P z^T + P_z I: isolator preload whose line of action turns with the table
        stiffness[3, 5] -= moment_x
        stiffness[4, 5] -= moment_y
        stiffness[5, 5] -= preload_moment_z
        for r in range(3):
            stiffness[3 + r, 3 + r] += preload_moment_z
    for c in range(6):  # Cholesky M = L L^T, L in the lower triangle
        total = mass[c, c]
        for i in range(c):
            total -= mass[c, i] * mass[c, i]
        mass[c, c] = np.sqrt(total)
        for r in range(c + 1, 6):
            total = mass[r, c]
            for i in range(c):
                total -= mass[r, i] * mass[c, i]
            mass[r, c] = total / mass[c, c]


@kernel
def _skew_into(x: float, y: float, z: float, out: FloatArray, slot: int) -> None:
    """out[slot] = S(v), S(v) w = v x w."""
    out[slot, 0, 0], out[slot, 0, 1], out[slot, 0, 2] = 0.0, -z, y
    out[slot, 1, 0], out[slot, 1, 1], out[slot, 1, 2] = z, 0.0, -x
    out[slot, 2, 0], out[slot, 2, 1], out[slot, 2, 2] = -y, x, 0.0


@kernel
def _acceleration(
    factor: FloatArray,
    damping: FloatArray,
    stiffness: FloatArray,
    force: FloatArray,
    equilibrium: FloatArray,
    x: FloatArray,
    v: FloatArray,
    out: FloatArray,
    row: int,
    rhs: FloatArray,
) -> None:
    """out[row] = x'' from M x'' = F - K (x + x0) - C x' with M = L L^T (``factor``);
    ``rhs`` is scratch (6,)."""
    for r in range(6):
        total = force[r]
        for c in range(6):
            total -= stiffness[r, c] * (x[c] + equilibrium[c]) + damping[r, c] * v[c]
        rhs[r] = total
    for r in range(6):  # L y = rhs
        total = rhs[r]
        for c in range(r):
            total -= factor[r, c] * rhs[c]
        rhs[r] = total / factor[r, r]
    for r in range(5, -1, -1):  # L^T x'' = y
        total = rhs[r]
        for c in range(r + 1, 6):
            total -= factor[c, r] * out[row, c]
        out[row, r] = total / factor[r, r]


@kernel
def _table_steps(
    table: Table,
    equilibrium: FloatArray,
    at: FloatArray,
    half: FloatArray,
    pieces: Pieces,
    first: int,
    count: int,
    h: float,
    x: FloatArray,
    xdot: FloatArray,
    out: FloatArray,
) -> None:
    """``count`` RK4 steps of x'' = M^-1 (F - K (x + x0) - C x') from local sample
    ``first``; x, x' are updated in place and out[i] = [x, x', x''] at sample first + i.
    Motion arrays are (N, 3, masses, 3): d, d', d'' at the samples (``at``), the mid-steps
    (``half``) and the pieces of the steps split at a knot (``pieces``): a step is one RK4
    step on [t_k, t_k+1], or one per piece, each from the motion after the jump at its start
    to the left limit at its end."""
    piece_first, piece_count, piece_length, piece_start, piece_mid, piece_end = pieces
    m_, c_, k_ = np.empty((6, 6)), np.empty((6, 6)), np.empty((6, 6))
    f_ = np.empty(6)
    acc = np.empty((4, 6))  # k1..k4 of the velocity
    work = np.empty((6, 6))
    x2, v2, x3, v3, x4, v4 = work[0], work[1], work[2], work[3], work[4], work[5]
    scratch = np.empty((4, 3, 3))
    rhs = np.empty(6)
    _assemble(table, at, first, m_, c_, k_, f_, scratch)
    _acceleration(m_, c_, k_, f_, equilibrium, x, xdot, acc, 0, rhs)
    for c in range(6):
        out[0, c], out[0, 6 + c], out[0, 12 + c] = x[c], xdot[c], acc[0, c]
    for step in range(count):
        i = first + step
        n_pieces = max(piece_count[i], 1)
        for p in range(n_pieces):
            if piece_count[i] == 0:
                length, mids, mid, ends, end = h, half, i, at, i + 1
            else:
                j = piece_first[i] + p
                length, mids, mid, ends, end = piece_length[j], piece_mid, j, piece_end, j
                if p > 0:  # x'' at the piece's start, after the jump
                    _assemble(table, piece_start, j, m_, c_, k_, f_, scratch)
                    _acceleration(m_, c_, k_, f_, equilibrium, x, xdot, acc, 0, rhs)
            _assemble(table, mids, mid, m_, c_, k_, f_, scratch)
            for c in range(6):
                x2[c] = x[c] + 0.5 * length * xdot[c]
                v2[c] = xdot[c] + 0.5 * length * acc[0, c]
            _acceleration(m_, c_, k_, f_, equilibrium, x2, v2, acc, 1, rhs)
            for c in range(6):
                x3[c] = x[c] + 0.5 * length * v2[c]
                v3[c] = xdot[c] + 0.5 * length * acc[1, c]
            _acceleration(m_, c_, k_, f_, equilibrium, x3, v3, acc, 2, rhs)
            for c in range(6):
                x4[c] = x[c] + length * v3[c]
                v4[c] = xdot[c] + length * acc[2, c]
            _assemble(table, ends, end, m_, c_, k_, f_, scratch)
            _acceleration(m_, c_, k_, f_, equilibrium, x4, v4, acc, 3, rhs)
            for c in range(6):
                x[c] = x[c] + length / 6 * (xdot[c] + 2 * v2[c] + 2 * v3[c] + v4[c])
                xdot[c] = xdot[c] + length / 6 * (
                    acc[0, c] + 2 * acc[1, c] + 2 * acc[2, c] + acc[3, c]
                )
        if piece_count[i] != 0:  # the step ended on a left limit: x'' after the jump
            _assemble(table, at, i + 1, m_, c_, k_, f_, scratch)
        _acceleration(m_, c_, k_, f_, equilibrium, x, xdot, acc, 0, rhs)
        for c in range(6):
            out[step + 1, c], out[step + 1, 6 + c], out[step + 1, 12 + c] = (
                x[c], xdot[c], acc[0, c]
            )  # fmt: skip
