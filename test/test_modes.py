"""Kinds of modes (issue 13): each eigenvalue s of the first-order system is oscillatory,
overdamped, divergent or neutral (s = 0) by the sign of Re s, checked on systems whose s is known
in closed form, on every twin, in ``vib-twin modes`` (text and --json), and in the pairing
with the paper's modes, which takes oscillatory modes only.

Tolerances: the eigenvalue's own error bound (N eps ||B|| kappa, ``StateEigenvalue.error_bound``)
plus the rounding of the closed form; a few eps where only float arithmetic separates two
numbers.
"""

from __future__ import annotations

import cmath
import json
import math
import re
from typing import Any

import numpy as np
import pytest
import scipy.optimize
from conftest import vib_twin

from vib_twin.analysis.report_content import mode_rows
from vib_twin.models.modes import (
    Mode,
    ModeKind,
    StateEigenvalue,
    modal_analysis,
    state_eigenvalues,
    state_space_modes,
)
from vib_twin.models.reflexion_joint import DOF_NAMES, ReflexionJointModel
from vib_twin.systems import get_system, load_values
from vib_twin.systems.base import ReferenceMode, pair_with_reference

EPS = float(np.finfo(float).eps)
KEYS = {
    "kind",
    "frequency_hz",
    "damped_frequency_hz",
    "damping_ratio",
    "time_constant_s",
    "dominant",
    "shape",
}


def one_dof(m: float, c: float, k: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.array([[m]]), np.array([[c]]), np.array([[k]])


def eigenvalues(m: np.ndarray, c: np.ndarray, k: np.ndarray) -> list[StateEigenvalue]:
    return sorted(state_eigenvalues(m, c, k), key=lambda e: (e.value.real, e.value.imag))


def assert_close(got: complex, exact: complex, bound: float) -> None:
    assert abs(got - exact) <= bound + 4 * EPS * abs(exact), (got, exact, bound)


def assert_rel(got: float | None, exact: float, rel: float) -> None:
    assert got is not None and abs(got - exact) <= rel * abs(exact), (got, exact, rel)


def rate(mode: Mode) -> float:
    assert mode.time_constant_s is not None
    return 1.0 / mode.time_constant_s


# ------------------------------------------------------------------ closed-form systems


def test_mass_on_a_negative_spring_diverges_at_sqrt_k_over_m() -> None:
    m, k = 2.0, 50.0  # m z'' = +k z: s = +-sqrt(k/m) = +-5 1/s
    system = one_dof(m, 0.0, -k)
    low, high = eigenvalues(*system)
    assert low.value.imag == 0.0 and high.value.imag == 0.0
    assert_close(high.value, math.sqrt(k / m), high.error_bound)
    assert_close(low.value, -math.sqrt(k / m), low.error_bound)
    modes = {mode.kind: mode for mode in state_space_modes(*system, ("z",))}
    assert set(modes) == {ModeKind.DIVERGENT, ModeKind.OVERDAMPED}
    for mode in modes.values():  # a real eigenvalue has no frequency and no damping ratio
        assert (mode.frequency_hz, mode.damped_frequency_hz, mode.damping_ratio) == (None,) * 3
        assert_rel(rate(mode), math.sqrt(k / m), high.error_bound / 5 + 4 * EPS)
    # with a damper the growth slows: s = (-c +- sqrt(c^2 + 4 m k)) / 2m
    c = 4.0
    low, high = eigenvalues(*one_dof(m, c, -k))
    root = math.sqrt(c * c + 4 * m * k)
    assert_close(high.value, (-c + root) / (2 * m), high.error_bound)
    assert_close(low.value, (-c - root) / (2 * m), low.error_bound)


@pytest.mark.parametrize("c", [0.0, 0.5, 4.0, 10.0])  # undamped, light, critical, heavy
def test_one_dof_oscillator_by_its_damping(c: float) -> None:
    m, k = 1.0, 4.0  # omega_n = 2 rad/s; critical damping c = 2 sqrt(k m) = 4
    (mode, *more) = modes = modal_analysis(*one_dof(m, c, k), ("z",))
    values = eigenvalues(*one_dof(m, c, k))
    zeta = c / (2 * math.sqrt(k * m))
    if zeta < 1.0:
        assert not more and mode.kind is ModeKind.OSCILLATORY
        (e,) = values
        exact = complex(-zeta * 2.0, 2.0 * math.sqrt(1 - zeta**2))
        assert_close(e.value, exact, e.error_bound)
        assert_rel(mode.frequency_hz, 1 / math.pi, 4 * EPS)  # 2 rad/s
        assert mode.damping_ratio is not None and mode.damped_frequency_hz is not None
        assert abs(mode.damping_ratio - zeta) <= 2 * e.error_bound / abs(exact) + 4 * EPS
        if c == 0.0:  # undamped: exactly zero, not a round-off "divergent" or -0.0
            assert math.copysign(1.0, mode.damping_ratio) == 1.0 and mode.damping_ratio == 0.0
            assert mode.time_constant_s is None
        else:
            assert abs(rate(mode) - zeta * 2.0) <= e.error_bound + 4 * EPS * zeta * 2.0
        return
    # critical (a defective double root) and heavier: two real, decaying entries
    assert [md.kind for md in modes] == [ModeKind.OVERDAMPED] * 2
    root = math.sqrt(c * c - 4 * m * k)
    exact = sorted([(c - root) / (2 * m), (c + root) / (2 * m)])
    bounds = [e.error_bound for e in sorted(values, key=lambda e: -e.value.real)]
    for md, s, bound in zip(modes, exact, bounds, strict=True):
        assert md.frequency_hz is None and md.damping_ratio is None
        assert abs(rate(md) - s) <= bound + 4 * EPS * s


def test_circulatory_stiffness_flutters_without_damping() -> None:
    # M = I, K = [[k, q], [-q, k]] (a follower force): s^2 = -(k -+ i q), so one pair has
    # Re s = +Im sqrt(k + i q): divergent, with a frequency; the other pair decays as much.
    k, q = 100.0, 30.0
    root = cmath.sqrt(complex(k, q))  # alpha + i beta, both > 0
    m, c, kk = np.eye(2), np.zeros((2, 2)), np.array([[k, q], [-q, k]])
    growing, decaying = sorted(eigenvalues(m, c, kk), key=lambda e: -e.value.real)
    assert_close(growing.value, complex(root.imag, root.real), growing.error_bound)
    assert_close(decaying.value, complex(-root.imag, root.real), decaying.error_bound)
    modes = {md.kind: md for md in state_space_modes(m, c, kk, ("a", "b"))}
    assert set(modes) == {ModeKind.DIVERGENT, ModeKind.OSCILLATORY}
    flutter = modes[ModeKind.DIVERGENT]
    assert flutter.damped_frequency_hz is not None and flutter.damping_ratio is not None
    tol = growing.error_bound / abs(root) + 4 * EPS
    assert_rel(flutter.damped_frequency_hz, root.real / (2 * math.pi), tol)
    assert_rel(flutter.frequency_hz, abs(root) / (2 * math.pi), tol)
    zeta_error = 2 * growing.error_bound / abs(root) + 4 * EPS  # of -Re s / |s|, absolute
    assert abs(flutter.damping_ratio + root.imag / abs(root)) <= zeta_error
    assert_rel(rate(flutter), root.imag, growing.error_bound / root.imag + 4 * EPS)


def test_free_mass_is_neutral() -> None:
    m, c = 3.0, 2.0  # no spring: s = 0 and, with a damper, s = -c/m
    neutral, damped = state_space_modes(*one_dof(m, c, 0.0), ("z",))
    assert neutral.kind is ModeKind.NEUTRAL and neutral.time_constant_s is None
    assert damped.kind is ModeKind.OVERDAMPED
    assert_rel(damped.time_constant_s, m / c, 4 * EPS)
    # undamped: the defective double zero (z = z0 + v t) stays two zeros, not a tiny pair
    free = state_space_modes(*one_dof(m, 0.0, 0.0), ("z",))
    assert [md.kind for md in free] == [ModeKind.NEUTRAL] * 2
    assert all(md.frequency_hz is None and md.time_constant_s is None for md in free)


def test_pairing_takes_the_first_oscillatory_mode_of_the_dof() -> None:
    def mode(kind: ModeKind, hz: float | None, dominant: str) -> Mode:
        real = hz is None
        return Mode(kind, hz, hz, None if real else 0.01, 1.0, {dominant: 1.0}, dominant)

    modes = [
        mode(ModeKind.OVERDAMPED, None, "x"),
        mode(ModeKind.DIVERGENT, None, "x"),
        mode(ModeKind.DIVERGENT, 3.0, "y"),  # a growing pair: not paired either
        mode(ModeKind.OSCILLATORY, 5.0, "x"),
        mode(ModeKind.OSCILLATORY, 7.0, "x"),
    ]
    reference = [
        ReferenceMode("x one", "x", 4.0, "s"),
        ReferenceMode("y", "y", 3.0, "s"),
        ReferenceMode("x two", "x", 8.0, "s"),
        ReferenceMode("x three", "x", 9.0, "s"),
    ]
    assert pair_with_reference(modes, reference) == [3, None, 4, None]
    rows = mode_rows(modes, reference)  # the report's modal table pairs the same way
    assert [(r.number, r.paper_label) for r in rows if r.paper_label] == [
        (4, "x one"),
        (5, "x two"),
        (None, "y"),
        (None, "x three"),
    ]
    assert [r.kind for r in rows[:5]] == [md.kind.value for md in modes]
    assert math.isnan(rows[0].model_hz) and rows[0].time_constant_s == 1.0


# ------------------------------------------------------------------ the twins


def twin_modes(name: str, **overrides: Any) -> list[Mode]:
    system = get_system(name)
    return system.modes(load_values(system, None, overrides))


@pytest.mark.parametrize("name", ["cab_seat", "isolation_table"])
def test_linear_twins_have_oscillatory_modes_only(name: str) -> None:
    modes = twin_modes(name)
    for md in modes:
        assert md.kind is ModeKind.OSCILLATORY and md.damping_ratio is not None
        assert 0.0 < md.damping_ratio < 1.0 and md.time_constant_s is not None


def test_cab_seat_with_a_heavy_seat_damper_has_an_overdamped_seat() -> None:
    # seat alone on a rigid cab: m s^2 + c s + k = 0 has real roots once c > 2 sqrt(k m)
    modes = twin_modes("cab_seat", seat_damping=3000.0)
    seat = [md for md in modes if md.dominant == "seat_z"]
    assert [md.kind for md in seat] == [ModeKind.OVERDAMPED] * 2
    assert [md.kind for md in modes if md.dominant != "seat_z"] == [ModeKind.OSCILLATORY] * 3


def test_joint_kinds_and_what_makes_them() -> None:
    kinds = [(md.kind, md.dominant) for md in twin_modes("reflexion_joint")]
    assert kinds == [
        (ModeKind.OSCILLATORY, "ball_roll"),
        (ModeKind.OVERDAMPED, "slider_x"),
        (ModeKind.DIVERGENT, "slider_x"),
        (ModeKind.DIVERGENT, "ball_pitch"),  # flutter: pitch/yaw grow through the seals
        (ModeKind.DIVERGENT, "ball_yaw"),
        (ModeKind.OSCILLATORY, "ball_x"),
        (ModeKind.OSCILLATORY, "ball_z"),
        (ModeKind.OSCILLATORY, "ball_y"),
    ]
    # Without seal damping nothing grows but the slider: the pitch/yaw growth is the seals'
    # damping acting through the circulatory pressure stiffness, and round-off alone leaves
    # those pairs undamped (zeta exactly 0), not divergent.
    undamped = twin_modes("reflexion_joint", loss_factor=0.0)
    assert [(md.kind, md.dominant) for md in undamped if md.frequency_hz is None] == [
        (ModeKind.OVERDAMPED, "slider_x"),
        (ModeKind.DIVERGENT, "slider_x"),
    ]
    pairs = [md for md in undamped if md.frequency_hz is not None]
    assert all(md.kind is ModeKind.OSCILLATORY and md.damping_ratio == 0.0 for md in pairs)
    # No gravity: the slider and the roll have no restoring force at all
    no_gravity = twin_modes("reflexion_joint", gravity=0.0)
    free = [md.dominant for md in no_gravity if md.kind is ModeKind.NEUTRAL]
    assert sorted(free) == ["ball_roll"] * 2 + ["slider_x"] * 2


def test_joint_slider_diverges_under_its_weight_on_the_tilted_pipe() -> None:
    """Statics: along the pipe the slider feels no restoring force (slope 0), and pitching the
    pipe by d theta pushes it with m1 g cos(theta) d theta; with the pitch stiffness that makes
    the (slider, pitch) stiffness indefinite: one real s > 0. Its value against the real root
    of det(s^2 M + s C + K), found by bisection (no eigen-solver)."""
    model = ReflexionJointModel()
    p = model.parameters
    q = model.equilibrium()
    m, c, k = model.linearize(q, contact=False)
    slider, pitch = DOF_NAMES.index("slider_x"), DOF_NAMES.index("ball_pitch")
    weight = p.slider_mass * p.gravity
    step = 1e-6  # the central-difference step of _static_jacobian in x_G and theta
    fd_error = EPS * weight / step + weight * step**2  # rounding + truncation
    assert abs(k[slider, slider]) <= fd_error
    assert k[slider, pitch] == pytest.approx(weight * math.cos(q[pitch]), abs=fd_error)
    assert k[slider, slider] * k[pitch, pitch] - k[slider, pitch] * k[pitch, slider] < 0

    def characteristic(s: float) -> float:
        return float(np.linalg.det(s * s * m + s * c + k))

    real = [e for e in state_eigenvalues(m, c, k) if e.value.imag == 0.0]
    (growing,) = [e for e in real if e.value.real > 0]
    (decaying,) = [e for e in real if e.value.real < 0]
    for e, bracket in ((growing, (0.1, 10.0)), (decaying, (-10.0, -0.1))):
        root = scipy.optimize.brentq(characteristic, *bracket, xtol=1e-15, rtol=4 * EPS)
        assert abs(e.value.real - root) <= e.error_bound + 4 * EPS * abs(root)
    modes = model.modes()
    (divergent,) = [md for md in modes if md.kind is ModeKind.DIVERGENT and not md.frequency_hz]
    assert divergent.dominant == "slider_x"
    assert_rel(rate(divergent), growing.value.real, 4 * EPS)


# ------------------------------------------------------------------ vib-twin modes


def modes_json(*args: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(vib_twin("modes", *args, "--json").stdout)
    return doc


def check_schema(entry: dict[str, Any]) -> None:
    assert set(entry) == KEYS
    tau = entry["time_constant_s"]
    if entry["frequency_hz"] is None:  # a real eigenvalue
        assert entry["kind"] in ("overdamped", "divergent", "neutral")
        assert entry["damped_frequency_hz"] is None and entry["damping_ratio"] is None
        assert (tau is None) == (entry["kind"] == "neutral") and (tau is None or tau > 0)
        return
    assert entry["kind"] in ("oscillatory", "divergent")
    assert entry["frequency_hz"] > 0 and entry["damped_frequency_hz"] > 0
    zeta = entry["damping_ratio"]
    assert (zeta < 0) == (entry["kind"] == "divergent") and zeta < 1
    assert tau is None if zeta == 0 else tau > 0


def test_modes_json_gives_every_entry_a_kind_and_the_same_keys() -> None:
    for name in ("cab_seat", "isolation_table"):
        for entry in modes_json(name)["modes"]:
            check_schema(entry)
            assert entry["kind"] == "oscillatory"
    doc = modes_json("reflexion_joint")
    for entry in doc["modes"]:
        check_schema(entry)
    by_kind = [(e["kind"], e["frequency_hz"] is None) for e in doc["modes"]]
    assert by_kind.count(("overdamped", True)) == 1 and by_kind.count(("divergent", True)) == 1
    for e in doc["modes"]:
        if e["kind"] == "divergent" and e["frequency_hz"] is not None:
            # the joint's pair frequency is |s| / 2 pi, so tau = 1 / (|zeta| 2 pi f)
            expected = 1 / (abs(e["damping_ratio"]) * 2 * math.pi * e["frequency_hz"])
            assert_rel(e["time_constant_s"], expected, 8 * EPS)
    assert [m["kind"] for m in modes_json("cab_seat", "--set", "seat_damping=3000")["modes"]] == [
        "overdamped", "oscillatory", "oscillatory", "overdamped", "oscillatory",
    ]  # fmt: skip


def test_modes_json_pairs_the_paper_with_oscillatory_modes_only() -> None:
    doc = modes_json("reflexion_joint")
    rows = {r["mode"]: r for r in doc["reference"]}
    pitch = rows["coupled vertical/pitch"]  # the model's pitch pair grows: no pairing
    assert pitch["model_mode"] is None and pitch["model_hz"] is None
    assert pitch["error_percent"] is None
    ball = rows["ball X on the seals"]
    entry = doc["modes"][ball["model_mode"] - 1]
    assert entry["kind"] == "oscillatory" and entry["dominant"] == "ball_x"
    assert ball["model_hz"] == entry["frequency_hz"]
    seat = modes_json("cab_seat", "--set", "seat_damping=3000")["reference"][0]
    assert seat["mode"] == "seat vertical" and seat["model_mode"] is None


def test_modes_text_says_what_a_real_eigenvalue_does() -> None:
    out = vib_twin("modes", "reflexion_joint").stdout
    doc = modes_json("reflexion_joint")
    lines = [ln for ln in out.splitlines() if re.match(r"\s+mode \d+:", ln)]
    assert len(lines) == len(doc["modes"])
    for line, entry in zip(lines, doc["modes"], strict=True):
        tau = entry["time_constant_s"]
        if entry["frequency_hz"] is None:
            assert "Hz" not in line and "zeta" not in line
            words = {
                "overdamped": f"overdamped (real eigenvalue), time constant {tau:#.3g} s",
                "divergent": f"divergent (statically unstable), grows e-fold in {tau:#.3g} s",
            }[entry["kind"]]
            assert words in line
        elif entry["kind"] == "divergent":
            assert f"divergent (flutter), grows e-fold in {tau / 3600:#.3g} h" in line
        else:
            assert "divergent" not in line and f"{entry['frequency_hz']:8.3f} Hz" in line
        assert f"dominant {entry['dominant']}" in line
    assert "zeta  1.000" not in out and "zeta -1.000" not in out
    pitch = next(ln for ln in out.splitlines() if ln.strip().startswith("coupled vertical/pitch"))
    assert "no oscillatory mode dominated by ball_pitch (mode 4 is divergent at 3.84 Hz)" in pitch
    ball = next(ln for ln in out.splitlines() if ln.strip().startswith("ball X on the seals"))
    assert "975.00" in ball and "%" in ball
