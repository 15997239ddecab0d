"""Linear structural dynamics shared by the linear twins.

A base-excited second-order system

    M z'' + C z' + K z = C_b q' + K_b q

(z: generalised coordinates, q: prescribed base displacements) is written in first-order
form with the state ``x = [z, z' - M^-1 C_b q]``. That change of variable removes q' from
the state equation, so a piecewise-linear base displacement (first-order hold) is
integrated *exactly* by the matrix exponential; no q' samples are needed to advance the
state, only to evaluate the acceleration output.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from vib_twin.models.compiled import kernel
from vib_twin.models.errors import ModelError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DiscreteBaseExcitedSystem:
    """Exact first-order-hold discretisation of a base-excited linear system.

    ``x[k+1] = phi x[k] + gamma_0 q[k] + gamma_1 q[k+1]`` with x the transformed state of
    the module docstring. ``outputs`` maps a state and base sample to z, z', z''.
    """

    dt: float
    phi: FloatArray
    gamma_0: FloatArray
    gamma_1: FloatArray
    minv: FloatArray
    damping: FloatArray
    stiffness: FloatArray
    base_damping: FloatArray
    base_stiffness: FloatArray

    @property
    def n_dof(self) -> int:
        return int(self.damping.shape[0])

    def initial_state(self, z0: FloatArray, zdot0: FloatArray, q0: FloatArray) -> FloatArray:
        """State vector for given initial coordinates, velocities and base displacement."""
        w0 = zdot0 - self.minv @ self.base_damping @ q0
        return np.concatenate([z0, w0])

    def step(self, x: FloatArray, q_now: FloatArray, q_next: FloatArray) -> FloatArray:
        """Advance one step under a linear base displacement between the two samples."""
        result: FloatArray = self.phi @ x + self.gamma_0 @ q_now + self.gamma_1 @ q_next
        return result

    def outputs(
        self, x: FloatArray, q: FloatArray, qdot: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Coordinates, velocities and accelerations at a sample (works on row stacks too).

        ``x`` may be (2n,) or (N, 2n) with ``q``/``qdot`` (m,) or (N, m). All three are
        linear in (x, q, q'); the maps are formed once (:attr:`_output_maps`).
        """
        n = self.n_dof
        velocity_of_q, acc_of_x, acc_of_q, acc_of_qdot = self._output_maps
        z = x[..., :n]
        zdot = x[..., n:] + q @ velocity_of_q
        zddot = x @ acc_of_x + q @ acc_of_q + qdot @ acc_of_qdot
        return z, zdot, zddot

    @cached_property
    def _output_maps(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """z' = w + q Vq; z'' = M^-1 (Cb q' + Kb q - C z' - K z) = x Ax + q Aq + q' Av, as
        right-multiplying matrices (rows: samples)."""
        velocity_of_q = (self.minv @ self.base_damping).T
        acc_of_x = np.vstack([-self.stiffness.T, -self.damping.T]) @ self.minv.T
        acc_of_q = (self.base_stiffness.T - velocity_of_q @ self.damping.T) @ self.minv.T
        acc_of_qdot = self.base_damping.T @ self.minv.T
        return velocity_of_q, acc_of_x, acc_of_q, acc_of_qdot

    def response(
        self, x0: FloatArray, q: FloatArray, qdot: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """z, z', z'' at every sample of the base history (``q``, ``qdot``: (N, m)) from
        state ``x0``: :meth:`outputs` of the states, computed in the eigen-coordinates of
        ``phi`` (:class:`ModalRecursion`) with the state-to-output maps folded into the modal
        back-transform. Equal to stepping :meth:`step` to rounding (the tests bound it by
        2 n eps cond(V) min(N, 1 / (1 - max|lambda|)) of the response's scale: n terms per
        step, V the eigenvectors of ``phi``); stepped if ``phi`` is not safely diagonalisable.
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        recursion = self._recursion
        if recursion is None or q.shape[0] < 2:
            return self.outputs(self.run_stepwise(x0, q), q, qdot)
        modal = recursion.modal_history(x0, q)
        of_modal, velocity_of_q, acc_of_q, acc_of_qdot = self._response_maps
        # each output its own contiguous product, the base terms added in place: strided
        # column blocks of one wide product cost more than the products themselves
        z = modal @ of_modal[0]
        zdot = modal @ of_modal[1]
        zdot += q @ velocity_of_q
        zddot = modal @ of_modal[2]
        zddot += q @ acc_of_q
        zddot += qdot @ acc_of_qdot
        z[0], zdot[0], zddot[0] = self.outputs(x0, q[0], qdot[0])  # exact initial state
        return z, zdot, zddot

    @cached_property
    def _response_maps(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Modal coordinates -> z, w, x Ax (3, 2r, n), and the base maps of z', z''."""
        velocity_of_q, acc_of_x, acc_of_q, acc_of_qdot = self._output_maps
        n = self.n_dof
        recursion = self._recursion
        if recursion is None:
            raise ModelError("no modal form: the response is stepped, not projected")
        back = recursion.out_of  # (2r, 2n): modal -> [z, w]
        of_modal = np.stack([back[:, :n], back[:, n:], back @ acc_of_x])
        return np.ascontiguousarray(of_modal), velocity_of_q, acc_of_q, acc_of_qdot

    def run_stepwise(self, x0: FloatArray, q: FloatArray) -> FloatArray:
        """States at every sample by :meth:`step`, one sample at a time (the live path)."""
        states = np.empty((q.shape[0], x0.shape[0]))
        states[0] = x0
        x = x0
        for k in range(1, q.shape[0]):
            x = self.step(x, q[k - 1], q[k])
            states[k] = x
        return states

    @cached_property
    def _recursion(self) -> ModalRecursion | None:
        return ModalRecursion.of(self.phi, self.gamma_0, self.gamma_1)


@dataclass(frozen=True)
class ModalRecursion:
    """``x[k+1] = phi x[k] + gamma_0 q[k] + gamma_1 q[k+1]`` in the eigen-coordinates of phi.

    With ``phi = V diag(lambda) V^-1`` each modal coordinate obeys the scalar recursion
    m[k+1] = lambda m[k] + u[k], u = V^-1 (gamma_0 q[k] + gamma_1 q[k+1]). The projections
    in and out are matrix products over the whole history (BLAS); only the scalar
    recursions are sequential, a compiled loop of a few flops per mode and sample. A real
    ``phi`` has conjugate eigenpairs: one of each pair is kept and doubled
    (x = sum w Re(V m)), which halves the work. The complex products are done as real ones
    on (re, im) pairs, which is what makes them fast.
    """

    eigenvalues: NDArray[np.complex128]  # (r,) the kept eigenvalues (Im >= 0)
    into: FloatArray  # (m, 4r): q -> interleaved (re, im) of u's q[k] part, then q[k+1] part
    out_of: FloatArray  # (2r, 2n): interleaved (re, im) of m -> x
    left: NDArray[np.complex128]  # (r, 2n) rows of V^-1: x -> m

    CONDITION_LIMIT = 1e6  # eigenvector condition number above which we keep the step loop

    @classmethod
    def of(cls, phi: FloatArray, gamma_0: FloatArray, gamma_1: FloatArray) -> ModalRecursion | None:
        """The modal form of ``phi``, or None when it is defective or ill-conditioned."""
        eigenvalues, vectors = np.linalg.eig(phi)
        # eig is real when every eigenvalue is (an overdamped system): the recursion is complex
        eigenvalues, vectors = eigenvalues.astype(np.complex128), vectors.astype(np.complex128)
        if np.linalg.cond(vectors) > cls.CONDITION_LIMIT:
            return None  # (nearly) repeated modes: keep the step loop
        pairs = int(np.count_nonzero(eigenvalues.imag > 0.0))
        if 2 * pairs + int(np.count_nonzero(eigenvalues.imag == 0.0)) != eigenvalues.size:
            return None  # not an exactly conjugate spectrum
        keep = eigenvalues.imag >= 0.0
        left = np.linalg.inv(vectors)[keep]
        weights = np.where(eigenvalues[keep].imag > 0.0, 2.0, 1.0)
        r = int(np.count_nonzero(keep))
        into = np.empty((gamma_0.shape[1], 4 * r))
        for part, gamma in enumerate((gamma_0, gamma_1)):
            drive = (left @ gamma).T  # (m, r)
            into[:, 2 * r * part : 2 * r * (part + 1) : 2] = drive.real
            into[:, 2 * r * part + 1 : 2 * r * (part + 1) : 2] = drive.imag
        right = vectors[:, keep] * weights  # (2n, r)
        out_of = np.empty((2 * right.shape[1], right.shape[0]))
        out_of[0::2], out_of[1::2] = right.real.T, -right.imag.T  # Re(a b) = ar br - ai bi
        return cls(eigenvalues=eigenvalues[keep], into=into, out_of=out_of, left=left)

    def modal_history(self, x0: FloatArray, q: FloatArray) -> FloatArray:
        """Modal coordinates (N, 2r) as interleaved (re, im), row 0 from ``x0``; states are
        ``modal_history @ out_of`` (and any linear output of the state is one more product)."""
        drive = q @ self.into  # (N, 2 * 2r): the q[k] and q[k+1] parts of u[k]
        modal = np.empty((q.shape[0], self.into.shape[1] // 2))
        modal[0] = (self.left @ x0).view(np.float64)
        _modal_recursion(self.eigenvalues, drive, modal.view(np.complex128))
        return modal


@kernel
def _modal_recursion(
    eigenvalues: NDArray[np.complex128], drive: FloatArray, modal: NDArray[np.complex128]
) -> None:
    """modal[k + 1] = eigenvalues * modal[k] + u[k] per mode, from modal[0], where
    u[k] = drive[k, first half] + drive[k + 1, second half] (as (re, im) pairs)."""
    r = eigenvalues.shape[0]
    for k in range(drive.shape[0] - 1):
        for i in range(r):
            u = complex(
                drive[k, 2 * i] + drive[k + 1, 2 * r + 2 * i],
                drive[k, 2 * i + 1] + drive[k + 1, 2 * r + 2 * i + 1],
            )
            modal[k + 1, i] = eigenvalues[i] * modal[k, i] + u


def discretize_base_excited(
    mass: FloatArray,
    damping: FloatArray,
    stiffness: FloatArray,
    base_damping: FloatArray,
    base_stiffness: FloatArray,
    dt: float,
) -> DiscreteBaseExcitedSystem:
    """Exact discretisation (matrix exponential, first-order hold on q) at step ``dt``."""
    if not np.isfinite(dt) or dt <= 0.0:
        raise ModelError(f"time step dt = {dt!r} s is invalid; it must be a positive number")
    n = mass.shape[0]
    m = base_stiffness.shape[1]
    minv: FloatArray = np.asarray(np.linalg.inv(mass), dtype=np.float64)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ stiffness, -minv @ damping]])
    b = np.vstack([minv @ base_damping, minv @ (base_stiffness - damping @ minv @ base_damping)])
    # Van Loan block: expm([[A, B, 0], [0, 0, I/dt], [0, 0, 0]] dt) holds the FOH integrals.
    big = np.zeros((2 * n + 2 * m, 2 * n + 2 * m))
    big[: 2 * n, : 2 * n] = a * dt
    big[: 2 * n, 2 * n : 2 * n + m] = b * dt
    big[2 * n : 2 * n + m, 2 * n + m :] = np.eye(m)
    e = scipy.linalg.expm(big)
    phi = e[: 2 * n, : 2 * n]
    gamma_a = e[: 2 * n, 2 * n : 2 * n + m]
    gamma_b = e[: 2 * n, 2 * n + m :]
    return DiscreteBaseExcitedSystem(
        dt=dt,
        phi=phi,
        gamma_0=gamma_a - gamma_b,
        gamma_1=gamma_b,
        minv=minv,
        damping=damping,
        stiffness=stiffness,
        base_damping=base_damping,
        base_stiffness=base_stiffness,
    )


def frequency_response(
    mass: FloatArray,
    damping: FloatArray,
    stiffness: FloatArray,
    base_damping: FloatArray,
    base_stiffness: FloatArray,
    frequency_hz: FloatArray,
) -> NDArray[np.complex128]:
    """Receptance from base displacement to coordinates, shape (F, n_dof, n_base)."""
    omega = 2 * np.pi * np.asarray(frequency_hz, dtype=float)
    out = np.empty((omega.size, mass.shape[0], base_stiffness.shape[1]), dtype=complex)
    for i, w in enumerate(omega):
        dyn = stiffness + 1j * w * damping - w**2 * mass
        out[i] = np.linalg.solve(dyn, base_stiffness + 1j * w * base_damping)
    return out
