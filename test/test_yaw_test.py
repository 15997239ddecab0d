"""The yaw-test reference (seed 002 eqs. 2-5) and PD law (eq. 7), and why 10 kHz lockstep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vib_twin.models.errors import ModelError
from vib_twin.models.yaw_test import (
    PdPositionLaw,
    YawReference,
    sampled_pd_spectral_radius,
)

SLIDER = 189.6  # kg, Table 2's m1
KP, KD = 1e5 * 1e3, 10 * 1e3  # 1e5 N/mm, 10 N s/mm in SI


def point_e_position(x: np.ndarray, arm: float) -> np.ndarray:
    """r_E of eq. 3 (m) for x = [X, Y, Z, x_G, phi, theta, psi], rows stacked on the last axis.

    The roll psi does not move E: E lies on the slider's axis, about which psi turns."""
    x = np.asarray(x, dtype=float)
    reach = x[..., 3] + arm
    phi, theta = x[..., 4], x[..., 5]
    return np.stack(
        [
            x[..., 0] + reach * np.cos(theta) * np.cos(phi),
            x[..., 1] + reach * np.sin(theta),
            x[..., 2] - reach * np.cos(theta) * np.sin(phi),
        ],
        axis=-1,
    )


def test_reference_path_is_the_arc_of_eq5_and_rates_are_derivatives() -> None:
    ref = YawReference()
    r = ref.slider_target + ref.arm
    for t in np.linspace(0.0, 2.0, 9):
        xe, ze, vx, vz = ref.point_e(float(t))
        assert math.hypot(xe - ref.equilibrium_x, ze) == pytest.approx(r, rel=1e-12)
        h = 1e-6
        xp, zp, _, _ = ref.point_e(float(t) + h)
        xm, zm, _, _ = ref.point_e(float(t) - h)
        assert vx == pytest.approx((xp - xm) / (2 * h), rel=1e-6, abs=1e-9)
        assert vz == pytest.approx((zp - zm) / (2 * h), rel=1e-6, abs=1e-9)
    assert ref.yaw(0.5)[0] == pytest.approx(math.pi / 18)  # 10 degrees at a quarter period
    # eq. 3 with the targets of eq. 4 lands on eq. 5
    phi = ref.yaw(0.3)[0]
    state = np.array([ref.equilibrium_x, 0.0, 0.0, ref.slider_target, phi, 0.0, 0.7])
    np.testing.assert_allclose(point_e_position(state, ref.arm)[[0, 2]], ref.point_e(0.3)[:2])


def test_pd_law_signs_saturation_and_nan_guard() -> None:
    law = PdPositionLaw(KP, KD, force_limit=5e4)
    fx, fz = law.command((1e-4, 0.0, 0.0, 0.0), (0.0, 1e-4, 0.0, 0.0))
    assert fx == pytest.approx(KP * 1e-4) and fz == pytest.approx(-KP * 1e-4)
    fx, _ = law.command((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    assert fx == 5e4  # saturated
    with pytest.raises(ModelError, match="non-finite"):
        law.command((0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 0.0))


def test_sampled_pd_needs_10khz_in_lockstep_and_20khz_with_one_step_delay() -> None:
    rho = {f: sampled_pd_spectral_radius(SLIDER, KP, KD, 1 / f) for f in (1e3, 2e3, 1e4)}
    assert rho[1e3] > 1.05 and rho[2e3] > 1.01  # unstable
    assert rho[1e4] < 1.0  # stable: the rig's default period 1e-4 s
    late = {f: sampled_pd_spectral_radius(SLIDER, KP, KD, 1 / f, 1) for f in (1e4, 2e4)}
    assert late[1e4] > 1.0 and late[2e4] < 1.0
    # and the continuous PD is of course stable: as the period shrinks rho -> 1 from below
    assert sampled_pd_spectral_radius(SLIDER, KP, KD, 1e-6) < 1.0


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ModelError, match="amplitude"):
        YawReference(amplitude=0.0)
    with pytest.raises(ModelError, match="proportional_gain"):
        PdPositionLaw(proportional_gain=math.nan)
    with pytest.raises(ModelError, match="period"):
        sampled_pd_spectral_radius(SLIDER, KP, KD, 0.0)
