"""Modes of ``M z'' + C z' + K z = 0`` from the eigenvalues s of its first-order form.

Each complex-conjugate pair of s is one entry, each real s another, and the sign of Re s
says what the entry is (:class:`ModeKind`). Round-off must not decide that sign: a part of
s smaller than its error bound is taken as zero (:func:`state_eigenvalues`), so an undamped
mode is oscillatory with zeta = 0 on every machine, not "divergent" by 1e-16.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from vib_twin.models.errors import ModelError

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


class ModeKind(StrEnum):
    OSCILLATORY = "oscillatory"  # a complex pair, Re s <= 0: decays (or not) as it oscillates
    OVERDAMPED = "overdamped"  # a real s < 0: decays without oscillating
    DIVERGENT = "divergent"  # Re s > 0: real, statically unstable; a pair, flutter
    NEUTRAL = "neutral"  # s = 0: no restoring force (a free body, a slider without a slope)


@dataclass(frozen=True)
class Mode:
    """One eigenvalue s of the first-order system (one of a conjugate pair) and its shape.

    ``frequency_hz``: natural frequency of a pair (linear twins: undamped, eig of K, M; the
    joint, whose K is not symmetric: |s| / 2 pi); ``damped_frequency_hz`` = Im s / 2 pi;
    ``damping_ratio`` = -Re s / |s| (negative for a growing pair). All three are None for a
    real s, whose "frequency" |s| / 2 pi would be no oscillation at all.
    ``time_constant_s`` = 1 / |Re s|, the e-folding time of the decay or, if divergent, of the
    growth; None when Re s is zero (an undamped pair, a neutral s = 0).
    """

    kind: ModeKind
    frequency_hz: float | None
    damped_frequency_hz: float | None
    damping_ratio: float | None
    time_constant_s: float | None
    shape: dict[str, float]
    dominant: str

    @property
    def oscillatory(self) -> bool:
        return self.kind is ModeKind.OSCILLATORY

    def sort_key(self) -> float:
        """Natural frequency of a pair, |s| / 2 pi of a real eigenvalue."""
        if self.frequency_hz is not None:
            return self.frequency_hz
        return 0.0 if self.time_constant_s is None else 1.0 / (2 * math.pi * self.time_constant_s)


@dataclass(frozen=True)
class StateEigenvalue:
    """An eigenvalue s of the state matrix, parts below its error bound set to zero, that
    bound, and the displacement part (first n components) of its right eigenvector."""

    value: complex
    error_bound: float
    displacement: ComplexArray


def state_matrix(mass: FloatArray, damping: FloatArray, stiffness: FloatArray) -> FloatArray:
    """A of x' = A x with x = [z, z']."""
    n = mass.shape[0]
    minv = np.linalg.inv(mass)
    a: FloatArray = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ stiffness, -minv @ damping]])
    return a


def state_eigenvalues(
    mass: FloatArray, damping: FloatArray, stiffness: FloatArray
) -> list[StateEigenvalue]:
    """Every real eigenvalue and one (Im s > 0) of every conjugate pair.

    Error bound of a computed s (LAPACK Users' Guide, "Error bounds for the nonsymmetric
    eigenproblem"): p(N) eps ||B||_1 kappa(s), the modest p(N) taken as the dimension N of
    the state, with B the balanced state matrix (the one LAPACK
    reduces; stiff and soft DOFs together make the unbalanced norm far larger) and
    kappa(s) = |y| |x| / |y^H x| from the right eigenvector x and the left one y, taken as
    the row of V^-1 so that a repeated eigenvalue keeps a finite kappa. A defective double
    eigenvalue (a free rigid body's zero, exact critical damping) has no finite kappa and
    moves by up to sqrt(p(N) eps) ||B|| instead; the bound is the smaller of the two. A real or
    imaginary part within the bound is set to zero.
    """
    balanced, transform = scipy.linalg.matrix_balance(state_matrix(mass, damping, stiffness))
    values, vectors = np.linalg.eig(balanced)
    try:
        left = np.linalg.inv(vectors)
    except np.linalg.LinAlgError:
        raise ModelError(
            "the state matrix has no basis of eigenvectors to working precision; "
            "its modes cannot be separated"
        ) from None
    with np.errstate(over="ignore"):  # a defective eigenvalue: kappa = inf, as it should
        kappa = np.linalg.norm(left, axis=1) * np.linalg.norm(vectors, axis=0)
    backward = balanced.shape[0] * np.finfo(float).eps  # p(N) eps
    norm = np.linalg.norm(balanced, 1)
    bound = np.minimum(backward * norm * kappa, math.sqrt(backward) * norm)
    n = mass.shape[0]
    displacement = (transform @ vectors)[:n]
    kept: list[StateEigenvalue] = []
    for s, err, shape in zip(values, bound, displacement.T, strict=True):
        if abs(s) <= err:
            re = im = 0.0
        else:
            re = 0.0 if abs(s.real) <= err else float(s.real)
            im = 0.0 if abs(s.imag) <= err else float(s.imag)
        if im >= 0.0:
            z = np.asarray(shape, dtype=np.complex128)
            kept.append(StateEigenvalue(complex(re, im), float(err), z))
    return kept


def kind_of(s: complex) -> ModeKind:
    if s.real > 0.0:
        return ModeKind.DIVERGENT
    if s == 0.0:
        return ModeKind.NEUTRAL
    return ModeKind.OSCILLATORY if s.imag > 0.0 else ModeKind.OVERDAMPED


def mode_of(
    s: complex,
    natural_hz: float | None,
    shape: FloatArray,
    mass_diagonal: FloatArray,
    dof_names: Sequence[str],
) -> Mode:
    """The entry of eigenvalue s; ``natural_hz`` is used for a pair only.

    The dominant DOF holds most of the shape's kinetic energy (phi_i^2 m_ii), meaningful even
    when the DOFs mix translations and rotations.
    """
    pair = s.imag > 0.0
    energy = shape**2 * mass_diagonal
    return Mode(
        kind=kind_of(s),
        frequency_hz=natural_hz if pair else None,
        damped_frequency_hz=s.imag / (2 * math.pi) if pair else None,
        damping_ratio=0.0 - s.real / abs(s) if pair else None,  # 0.0 - x: never -0.0
        time_constant_s=1.0 / abs(s.real) if s.real != 0.0 else None,
        shape={name: float(v) for name, v in zip(dof_names, shape, strict=True)},
        dominant=dof_names[int(np.argmax(energy))],
    )


def unit_shape(vector: ComplexArray | FloatArray) -> FloatArray:
    """The vector scaled to a largest component of +1; its real part (a real eigenvector,
    or a lightly damped one, is real after that scaling)."""
    scaled = vector / vector[np.argmax(np.abs(vector))]
    return np.asarray(np.real(scaled), dtype=np.float64)


def state_space_modes(
    mass: FloatArray, damping: FloatArray, stiffness: FloatArray, dof_names: Sequence[str]
) -> list[Mode]:
    """Modes of any (M, C, K), K need not be symmetric: a pair's natural frequency is |s|,
    its shape the state eigenvector's displacement part; ascending in |s|."""
    mass_diagonal = np.diag(mass)
    modes = [
        mode_of(
            e.value,
            abs(e.value) / (2 * math.pi),
            unit_shape(e.displacement),
            mass_diagonal,
            dof_names,
        )
        for e in state_eigenvalues(mass, damping, stiffness)
    ]
    return sorted(modes, key=Mode.sort_key)


def modal_analysis(
    mass: FloatArray,
    damping: FloatArray,
    stiffness: FloatArray,
    dof_names: tuple[str, ...],
    causes: Mapping[str, str] | None = None,
) -> list[Mode]:
    """Modes of a symmetric positive definite (M, K) with any damping, ascending.

    A pair's natural frequency and shape are those of the undamped mode (real eigenvectors
    of eig(K, M), scaled to a largest component of +1) it projects onto most (|Phi^T M z|,
    Phi mass-normalised); its damped values are its own. An overdamped mode is two real
    eigenvalues: two entries, shaped by their own eigenvectors.

    A K that is not positive definite is refused (:func:`restoring_modes`).
    """
    eigvals, eigvecs = restoring_modes(mass, stiffness, dof_names, causes)
    omega = np.sqrt(eigvals)
    mass_diagonal = np.diag(mass)
    free = set(range(len(omega)))
    modes: list[Mode] = []
    for e in sorted(state_eigenvalues(mass, damping, stiffness), key=lambda e: abs(e.value)):
        if e.value.imag > 0.0:
            weight = np.abs(eigvecs.T @ mass @ e.displacement)
            k = max(free, key=lambda j: float(weight[j]))
            free.discard(k)
            natural = float(omega[k] / (2 * math.pi))
            modes.append(
                mode_of(e.value, natural, unit_shape(eigvecs[:, k]), mass_diagonal, dof_names)
            )
        else:
            shape = unit_shape(e.displacement)
            modes.append(mode_of(e.value, None, shape, mass_diagonal, dof_names))
    return sorted(modes, key=Mode.sort_key)


def restoring_modes(
    mass: FloatArray,
    stiffness: FloatArray,
    dof_names: Sequence[str],
    causes: Mapping[str, str] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """eig(K, M) of a symmetric (M, K) whose every mode has a restoring stiffness; else a
    ModelError naming the DOFs without one and, from ``causes`` (DOF -> the parameters that
    give it its stiffness), what to change."""
    eigvals, eigvecs = scipy.linalg.eigh(stiffness, mass)
    unstable = np.flatnonzero(eigvals <= 0.0)
    if unstable.size:
        energy = eigvecs[:, unstable] ** 2 * np.diag(mass)[:, None]
        dofs = list(dict.fromkeys(dof_names[int(i)] for i in np.argmax(energy, axis=0)))
        hints = dict.fromkeys((causes or {}).get(d, "the spring constants") for d in dofs)
        raise ModelError(
            f"{', '.join(dofs)}: no restoring stiffness (eigenvalues "
            f"{', '.join(f'{v:.4g}' for v in eigvals[unstable])} 1/s^2 of the stiffness over "
            f"the mass: a rigid-body or statically unstable mode); check {'; '.join(hints)}"
        )
    return eigvals, eigvecs
