"""Property tests (hypothesis) of the parsers and the message handlers, on arbitrary input.

A parser either returns values that satisfy its contract or raises its own error naming the
source (file and line, key, message field) and what is valid; never another exception. The
nodes' real callbacks, on node objects made once in this process (a private ROS domain),
accept exactly the valid messages, ignore the rest with a throttled warning and keep their
state. Examples are derandomized and no example database is kept: a CI run is reproducible.
"""

from __future__ import annotations

import difflib
import math
import random
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import WrenchStamped
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vib_twin.config import (
    ParameterKind,
    ParameterSpec,
    coerce,
    load_params_file,
    parse_overrides,
)
from vib_twin.errors import ConfigError, VibTwinError
from vib_twin.excitation.errors import ExcitationFileError
from vib_twin.excitation.measured import (
    ACCELERATION_HEADER,
    DISPLACEMENT_HEADER,
    load_base_motion_csv,
)
from vib_twin.excitation.stage import StageTrajectory
from vib_twin.models.cab_seat import CabSeatModel
from vib_twin.models.modes import ModeKind
from vib_twin.ros_interface import MAX_ACCELERATION
from vib_twin.systems import cab_seat, isolation_table, reflexion_joint
from vib_twin.systems.reflexion_joint import (
    ACTUATOR_NAMES,
    CONTROLLER_SCHEMA,
    command_from_message,
    controller_from,
    measured_from_message,
)

# Every property runs derandomized (the same examples on every run) without a database.
BASE = settings(deadline=None, derandomize=True, database=None, print_blob=False)
FEW = settings(BASE, max_examples=40)
SOME = settings(BASE, max_examples=60)
NODES = settings(
    BASE, max_examples=40, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
SCHEMAS = {
    "cab_seat": cab_seat.SCHEMA,
    "isolation_table": isolation_table.SCHEMA,
    "reflexion_joint": reflexion_joint.SCHEMA,
}
INT64 = (-(2**63), 2**63 - 1)

# ------------------------------------------------------------------------ strategies

huge_ints = st.one_of(
    st.integers(min_value=2**63 - 2, max_value=2**63 + 2),
    st.integers(min_value=10**300, max_value=10**400),
    st.just(0).map(lambda _: 10**5000),  # more digits than Python will print
)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**6), max_value=10**6),
    huge_ints,
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.text(max_size=6),
    st.sampled_from(["1e6", "2.5", "nan", "", "stage_x", "/seat/imu"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=8,
)


@st.composite
def specs(draw: st.DrawFn) -> ParameterSpec:
    kind = draw(st.sampled_from(list(ParameterKind)))
    bounds = st.one_of(st.none(), st.floats(-1e3, 1e3), st.integers(-5, 5).map(float))
    low, high = draw(bounds), draw(bounds)
    choices: tuple[str, ...] = ()
    if kind in (ParameterKind.STRING, ParameterKind.STRING_ARRAY):
        choices = draw(st.sampled_from([(), ("scenario", "mount_imu"), ("a",)]))
    length = draw(st.sampled_from([None, 3, 4])) if kind is ParameterKind.FLOAT_ARRAY else None
    return ParameterSpec(
        "some_key",
        kind,
        0.0,
        "m",
        minimum=low,
        maximum=high,
        exclusive_minimum=draw(st.booleans()),
        choices=choices,
        length=length,
        zero_means=draw(st.sampled_from(["", "no limit"])),
    )


INVALID = object()


def expected_value(spec: ParameterSpec, raw: Any) -> Any:
    """What the spec means, restated: the canonical value, or INVALID."""

    def number(v: Any) -> float | None:
        if isinstance(v, bool) or not isinstance(v, int | float):
            return None
        try:
            f = float(v)
        except OverflowError:
            return None
        return f if math.isfinite(f) else None

    def in_range(x: float) -> bool:
        if spec.zero_means and x == 0:
            return True
        low, high = spec.minimum, spec.maximum
        if low is not None and (x < low or (spec.exclusive_minimum and x == low)):
            return False
        return high is None or x <= high

    kind = spec.kind
    if kind is ParameterKind.BOOL:
        return raw if isinstance(raw, bool) else INVALID
    if kind is ParameterKind.STRING:
        ok = isinstance(raw, str) and (not spec.choices or raw in spec.choices)
        return raw if ok else INVALID
    if kind is ParameterKind.STRING_ARRAY:
        items = raw if isinstance(raw, list | tuple) else [raw]
        ok = bool(items) and all(isinstance(t, str) and t for t in items)
        ok = ok and (not spec.choices or all(t in spec.choices for t in items))
        return list(items) if ok else INVALID
    if kind is ParameterKind.INT:
        ok = isinstance(raw, int) and not isinstance(raw, bool)
        ok = ok and INT64[0] <= raw <= INT64[1] and in_range(raw)
        return raw if ok else INVALID
    if kind is ParameterKind.FLOAT:
        x = number(raw)
        return x if x is not None and in_range(x) else INVALID
    items = raw if isinstance(raw, list | tuple) else [raw]
    numbers = [number(v) for v in items]
    if not numbers or any(x is None or not in_range(x) for x in numbers):
        return INVALID
    if spec.length is not None and len(numbers) not in (1, spec.length):
        return INVALID
    return numbers


def one_line(text: str) -> bool:
    return "\n" not in text and len(text) < 2000


# ------------------------------------------------------------------------ config


@SOME
@given(spec=specs(), raw=values)
def test_coerce_gives_the_canonical_value_or_names_key_value_and_range(
    spec: ParameterSpec, raw: Any
) -> None:
    want = expected_value(spec, raw)
    try:
        got = coerce(spec, raw, "params.yaml")
    except ConfigError as exc:
        message = str(exc)
        assert want is INVALID, f"valid {raw!r} refused: {message}"
        assert message.startswith("params.yaml: some_key = ") and one_line(message)
        assert f"valid: {spec.valid_range()}" in message
        return
    assert want is not INVALID, f"{raw!r} accepted as {got!r} against {spec}"
    assert got == want and type(got) is type(want)
    if isinstance(got, list):
        assert all(type(g) is type(w) for g, w in zip(got, want, strict=True))


schema_keys = st.sampled_from(sorted({k for s in SCHEMAS.values() for k in s.specs}))
cab_keys = st.sampled_from(sorted(cab_seat.SCHEMA.specs))


@st.composite
def typos(draw: st.DrawFn) -> tuple[str, str]:
    """(a valid key of 5+ characters, the key with one edit)."""
    key = draw(schema_keys.filter(lambda k: len(k) >= 5))
    i = draw(st.integers(0, len(key) - 1))
    letter = draw(st.sampled_from("abcdeimnorstxyz_."))
    edit = draw(st.sampled_from(["substitute", "delete", "insert", "transpose"]))
    if edit == "substitute":
        typo = key[:i] + letter + key[i + 1 :]
    elif edit == "delete":
        typo = key[:i] + key[i + 1 :]
    elif edit == "insert":
        typo = key[:i] + letter + key[i:]
    else:
        j = min(i + 1, len(key) - 1)
        typo = key[:i] + key[j] + key[i + 1 : j] + key[i] + key[j + 1 :] if j > i else key
    return key, typo


def _ratio(candidate: str, word: str) -> float:
    """As ``difflib.get_close_matches`` scores a candidate (the ratio is not symmetric)."""
    return difflib.SequenceMatcher(None, candidate, word).ratio()


@SOME
@given(system=st.sampled_from(sorted(SCHEMAS)), case=typos())
def test_a_key_one_edit_from_a_valid_one_gets_did_you_mean(
    system: str, case: tuple[str, str]
) -> None:
    schema = SCHEMAS[system]
    key, typo = case
    assume(key in schema.specs and typo not in schema.specs)
    with pytest.raises(ConfigError) as info:
        schema.check({typo: 1.0}, "--set")
    message = str(info.value)
    assert message.startswith(f"--set: unknown key '{typo}'; did you mean '") and one_line(message)
    suggested = message.split("did you mean '")[1].split("'")[0]
    # the suggestion is a real key, at least as close to the typo as the intended one
    assert suggested in schema.specs and _ratio(suggested, typo) >= _ratio(key, typo)


@SOME
@given(
    system=st.sampled_from(sorted(SCHEMAS)),
    items=st.lists(st.tuples(st.one_of(schema_keys, st.text(max_size=12)), values), max_size=5),
)
def test_schema_check_accepts_exactly_valid_mappings(
    system: str, items: list[tuple[str, Any]]
) -> None:
    schema = SCHEMAS[system]
    mapping = dict(items)
    first_bad = None
    for key, raw in mapping.items():
        spec = schema.specs.get(key)
        if spec is None or expected_value(spec, raw) is INVALID:
            first_bad = key
            break
    try:
        got = schema.check(mapping, "node cab_seat_sim parameter")
    except ConfigError as exc:
        message = str(exc)
        assert first_bad is not None, f"valid {mapping!r} refused: {message}"
        quoted = f"'{first_bad}'" if first_bad.isprintable() else repr(first_bad)
        assert message.startswith(f"node cab_seat_sim parameter: {first_bad} = ") or (
            message.startswith(f"node cab_seat_sim parameter: unknown key {quoted}")
        )
        assert one_line(message)
        if first_bad not in schema.specs:
            close = difflib.get_close_matches(first_bad, list(schema.specs), n=1, cutoff=0.6)
            assert ("did you mean" in message) == bool(close)
        return
    assert first_bad is None
    assert got == {k: expected_value(schema.specs[k], v) for k, v in mapping.items()}


# Numbers as engineers type them: YAML 1.1 reads 1e6, 2.0e6 and 5e+2 as strings.
typed_numbers = st.one_of(
    st.floats(-1e9, 1e9).map(repr),
    st.integers(-(10**9), 10**9).map(str),
    st.tuples(
        st.integers(-999, 999),
        st.sampled_from(["", ".", ".5", ".25"]),
        st.sampled_from(["e", "E"]),
        st.sampled_from(["", "+", "-"]),
        st.integers(0, 12),
    ).map(lambda p: f"{p[0]}{p[1]}{p[2]}{p[3]}{p[4]}"),
)


@SOME
@given(
    texts=st.lists(typed_numbers, min_size=1, max_size=4),
    junk=st.lists(st.text(max_size=10), max_size=3),
)
def test_overrides_read_numbers_as_typed_and_name_bad_items(
    texts: list[str], junk: list[str]
) -> None:
    parsed = parse_overrides([f"scalar={texts[0]}", f"array=[{', '.join(texts)}]"])
    assert parsed == {"scalar": float(texts[0]), "array": [float(t) for t in texts]}
    for text in junk:
        try:
            result = parse_overrides([text])
        except ConfigError as exc:
            key, sep, _ = text.partition("=")
            assert not sep or not key.strip()
            assert str(exc).startswith(f"--set {text!r}: expected KEY=VALUE")
            continue
        assert list(result) == [text.partition("=")[0].strip()]


HOSTILE_YAML = [
    b"",
    b"just text",
    b"- a\n- b\n",
    b"cab_seat_sim: 3\n",
    b"cab_seat_sim:\n  ros__parameters: [1, 2]\n",
    b"cab_seat_sim:\n  ros__parameters:\n",  # nothing under it: rcl refuses it
    b"cab_seat_sim:\n  ros__parameters:\n    cab_mass: 1.0\n    cab_mass: 2.0\n",  # twice
    b"cab_seat_sim:\n  ros__parameters: &a\n    x: *a\n",  # a mapping inside itself
    b"cab_seat_sim:\n  ros__parameters:\n    cab_mass: 2001-02-30\n",  # no such date
    b"cab_seat_sim:\n  ros__parameters:\n    cab_mass: " + b"9" * 5000 + b"\n",
    b"cab_seat_sim:\r  ros__parameters:\r    cab_mass: \xff\r",  # not UTF-8, CR lines
    b"\xef\xbb\xbfcab_seat_sim:\n  ros__parameters:\n    cab_mass: 3.2e2\n",  # BOM
    b"1: a\nb: c\n",
    b"cab_seat_sim:\n  ros__parameters:\n    cab_mass: [[[[[[[[[[[[]]]]]]]]]]]]\n",
    b"{a: [}\n",
    b"cab_seat_sim:\n  ros__parameters:\n    cab_mass: !!python/object:os.system x\n",
]


@st.composite
def params_documents(draw: st.DrawFn) -> tuple[bytes, dict[str, Any] | None]:
    """(file bytes, the cab_seat_sim parameters it holds if it is well formed)."""
    kind = draw(st.sampled_from(["typed", "dumped", "hostile", "bytes"]))
    if kind == "hostile":
        return draw(st.sampled_from(HOSTILE_YAML)), None
    if kind == "bytes":
        return draw(st.binary(max_size=60)), None
    keys = draw(st.lists(cab_keys, max_size=4, unique=True))
    if kind == "typed":
        texts = draw(st.lists(typed_numbers, min_size=len(keys), max_size=len(keys)))
        body = "".join(f"    {k}: {t}\n" for k, t in zip(keys, texts, strict=True))
        newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
        head = "cab_seat_sim:\n  ros__parameters:" + ("\n" if keys else " {}\n")  # (rcl: not empty)
        text = (head + body).replace("\n", newline)
        expected = {k: float(t) if not t.lstrip("-").isdigit() else int(t) for k, t in
                    zip(keys, texts, strict=True)}  # fmt: skip
        return text.encode(), expected
    params = {k: draw(values) for k in keys}
    document = {draw(st.sampled_from(["cab_seat_sim", "/**", "/cab_seat_sim"])): {
        "ros__parameters": params}}  # fmt: skip
    try:
        text = yaml.safe_dump(document, allow_unicode=True)
    except (yaml.YAMLError, ValueError):
        return b"cab_seat_sim: {}\n", None
    return text.encode(), None


@SOME
@given(case=params_documents())
def test_params_files_give_their_values_or_a_config_error_naming_the_file(
    case: tuple[bytes, dict[str, Any] | None], tmp_path_factory: pytest.TempPathFactory
) -> None:
    content, expected = case
    path = tmp_path_factory.getbasetemp() / "params.yaml"
    path.write_bytes(content)
    schema = cab_seat.SCHEMA
    try:
        raw = load_params_file(path, "cab_seat_sim")
        checked = schema.check(raw, str(path))
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith(str(path)) and one_line(message), message
        line = re.match(re.escape(str(path)) + r": line (\d+) ", message)
        if line:
            assert 1 <= int(line.group(1)) <= _line_count(content)
        if expected is not None:  # typed numbers are read: only a bad value is refused
            assert any(message.startswith(f"{path}: {k} = ") for k in expected), message
        return
    assert all(isinstance(k, str) for k in raw)
    if expected is not None:
        assert raw == expected
        assert checked == {k: expected_value(schema.specs[k], v) for k, v in raw.items()}


# ----------------------------------------------------------- physical sense of models


def _cab_values(**changes: Any) -> dict[str, Any]:
    return cab_seat.SCHEMA.validate(changes, "test")


line_points = st.tuples(
    st.floats(-2, 2), st.floats(-2, 2), st.floats(0, 2 * math.pi), st.lists(
        st.floats(-1.5, 1.5), min_size=4, max_size=4)
)  # fmt: skip


@FEW
@given(
    line=line_points,
    spread=st.lists(st.floats(-1.5, 1.5), min_size=8, max_size=8),
    stiffness=st.lists(st.floats(1e4, 1e8), min_size=4, max_size=4),
    collinear=st.booleans(),
)
def test_cab_mounts_on_one_line_are_refused_and_a_plane_of_them_carries_the_cab(
    line: tuple[float, float, float, list[float]],
    spread: list[float],
    stiffness: list[float],
    collinear: bool,
) -> None:
    if collinear:  # on the line through (x0, y0) at angle a, coincident points included
        x0, y0, angle, ts = line
        if ts[0] > 1.4:
            ts = [ts[0]] * 4  # all on one point
        xs = [x0 + t * math.cos(angle) for t in ts]
        ys = [y0 + t * math.sin(angle) for t in ts]
    else:
        xs, ys = spread[:4], spread[4:]
        xy = np.column_stack([xs, ys])
        sv = np.linalg.svd(xy - xy.mean(axis=0), compute_uv=False)
        assume(sv[-1] > 1e-2 * max(sv[0], 1e-9) and sv[-1] > 0.05)
    values = _cab_values(mount_x=xs, mount_y=ys, mount_stiffness=stiffness)
    if collinear:
        with pytest.raises(ConfigError, match="mount_x/mount_y .* collinear or coincident"):
            cab_seat.parameters_from(values)
        return
    modes = CabSeatModel(cab_seat.parameters_from(values)).modes()
    # positive stiffness on a plane of mounts: nothing diverges or floats free; each of the 4
    # DOFs gives a pair with a positive frequency or (heavily damped) two decaying reals
    pairs = [m for m in modes if m.kind is ModeKind.OSCILLATORY]
    reals = [m for m in modes if m.kind is ModeKind.OVERDAMPED]
    assert len(pairs) + len(reals) == len(modes) and 2 * len(pairs) + len(reals) == 8
    assert all(m.frequency_hz is not None and m.frequency_hz > 0 for m in pairs)


@FEW
@given(
    inertia=st.lists(st.floats(1.0, 5000.0), min_size=3, max_size=3),
    isolator_y=st.sampled_from([[0.5, -0.5, 0.5, -0.5], [0.0] * 4, [0.3] * 4]),
)
def test_table_inertia_must_be_a_rigid_body_and_isolators_not_on_a_line(
    inertia: list[float], isolator_y: list[float]
) -> None:
    a, b, c = sorted(inertia)
    assume(abs(c - (a + b)) > 1e-6 * c)  # away from the flat-plate limit
    values = isolation_table.SCHEMA.validate(
        {"table_inertia": inertia, "isolator_y": isolator_y}, "test"
    )
    try:
        isolation_table.parameters_from(values, ())
    except VibTwinError as exc:
        message = str(exc)
        if isolator_y[0] == isolator_y[1]:  # every isolator on the line y = const
            assert "isolator_x/isolator_y" in message and "collinear" in message
        else:
            assert c > a + b and "table_inertia" in message and "triangle" in message
        return
    assert isolator_y[0] != isolator_y[1] and c < a + b


@FEW
@given(
    slider=st.tuples(st.floats(0.1, 30.0), st.floats(0.1, 30.0)),
    ball=st.tuples(st.floats(0.1, 10.0), st.floats(0.1, 10.0)),
)
def test_joint_principal_moments_must_obey_the_triangle_inequality(
    slider: tuple[float, float], ball: tuple[float, float]
) -> None:
    (sx, sy), (bx, by) = slider, ball
    values = reflexion_joint.SCHEMA.validate(
        {"slider_inertia_x": sx, "slider_inertia_y": sy, "ball_inertia_x": bx,
         "ball_inertia_y": by}, "test"
    )  # fmt: skip
    margins = (2 * sy - sx, 2 * (sy + by) - (sx + bx))
    assume(all(abs(m) > 1e-6 for m in margins))
    bad = min(margins) < 0
    try:
        reflexion_joint.model_from(values)
    except ConfigError as exc:
        assert bad and "slider_inertia_x" in str(exc) and "triangle inequality" in str(exc)
        return
    assert not bad


# ------------------------------------------------------------------- CSV excitation

WORDS = ["abc", "1.2.3", "--", "0x1g", "1_", "one", "\x00"]
NONFINITE = ["nan", "NaN", "inf", "-inf", "Infinity", "1e999"]
BAD_HEADERS = ["t,q1,q2,q3", "time,q1,q2,q3,q4", "t,a1,a2,a3,a5", "t;q1;q2;q3;q4", "t,q1,q2,q3,a4"]
STEPS = [1e-3, 1 / 1024, 2.5e-3, 0.01, 0.1, 1e-4]
STARTS = [0.0, 0.5, 12.25, 1.7e9]  # 1.7e9 s: Unix-epoch stamps from a data logger


@dataclass
class CsvCase:
    content: bytes
    source: str  # displacement | acceleration
    highpass_hz: float
    error_line: int | None = None  # the line the error must name (0: none)
    error_text: str = ""  # a fragment the error must contain; "" = the file is valid
    rows: list[list[float]] = field(default_factory=list)
    junk: bool = False  # random content: only the error's form is checked


def _time_text(t: float, dt: float, style: str) -> str:
    if style == "repr":
        return repr(t)
    digits = max(0, math.ceil(-math.log10(dt / 1000.0)))  # rounding < 1e-3 of a step
    if style == "fixed":
        return f"{t:.{digits}f}"
    scale = max(abs(t), dt)
    return f"{t:.{max(1, math.ceil(math.log10(scale / dt)) + 4)}e}"


@st.composite
def csv_cases(draw: st.DrawFn) -> CsvCase:
    if draw(st.integers(0, 9)) == 0:
        junk = draw(st.one_of(st.binary(max_size=120), st.text(max_size=120).map(str.encode)))
        return CsvCase(junk, "displacement", 0.2, junk=True)
    source = draw(st.sampled_from(["displacement", "acceleration"]))
    header = DISPLACEMENT_HEADER if source == "displacement" else ACCELERATION_HEADER
    defect = draw(st.sampled_from([
        None, None, None, "text", "nonfinite", "empty_field", "fields", "repeat", "backwards",
        "gap", "jitter", "header", "few_rows", "no_rows", "empty", "only_comments", "not_utf8",
        "huge", "beyond", "step",
    ]))  # fmt: skip
    n = draw(st.integers(1, 3)) if defect == "few_rows" else draw(st.integers(4, 16))
    if defect == "no_rows":
        n = 0
    dt = draw(st.sampled_from(STEPS))
    t0 = draw(st.sampled_from(STARTS))
    if defect == "step":  # a sample rate beyond 1 Hz .. 1 MHz
        dt, t0 = draw(st.sampled_from([1e-7, 2.0])), 0.0
    style = draw(st.sampled_from(["repr", "fixed", "exp"]))
    if defect == "jitter":  # a coarse stamp ("0.5") may be off by half a step, by design
        style = "fixed"
    times = [t0 + k * dt for k in range(n)]
    j = draw(st.integers(1, max(1, n - 1)))  # the defective row (not the first)
    if defect == "repeat":
        times[j] = times[j - 1]
    elif defect == "backwards":
        times[j] = times[j - 1] - 0.5 * dt
    elif defect == "gap":
        times[j:] = [t + dt for t in times[j:]]
    elif defect == "jitter":
        times[j] += 0.3 * dt
    data = draw(st.lists(st.lists(st.floats(-10, 10), min_size=4, max_size=4), min_size=n,
                         max_size=n))  # fmt: skip
    texts = [[_time_text(t, dt, style), *(repr(v) for v in row)] for t, row in
             zip(times, data, strict=True)]  # fmt: skip
    column = draw(st.integers(0, 4))
    if defect == "text":
        texts[j][column] = draw(st.sampled_from(WORDS))
    elif defect == "nonfinite":
        texts[j][column] = draw(st.sampled_from(NONFINITE))
    elif defect == "empty_field":
        texts[j][column] = ""
    elif defect == "fields":
        texts[j] = texts[j][:-1] if draw(st.booleans()) else [*texts[j], "0.0"]
    elif defect == "huge":  # finite numbers whose derivative would overflow
        source, header = "displacement", DISPLACEMENT_HEADER
        for i, row in enumerate(texts):
            row[max(column, 1)] = repr((-1.0) ** i * 1e308)
    elif defect == "beyond":  # finite, beyond a mount's physical motion
        limit = "10.5" if source == "displacement" else "1000.5"
        texts[j][max(column, 1)] = draw(st.sampled_from([limit, "-" + limit, "1e300"]))
    if t0 == 0.0 and defect is None and draw(st.booleans()):
        texts[0][0] = "0e500"  # zero, spelt with an exponent beyond a double's
    lines: list[str] = []
    for i in range(draw(st.integers(0, 2))):
        lines.append(f"# logger export {i}")
    header_text = ",".join(header)
    if defect == "header":
        header_text = draw(st.sampled_from(BAD_HEADERS))
    if draw(st.booleans()):
        header_text = " " + header_text.replace(",", " , ") + " "
    lines.append(header_text)
    header_line = len(lines)
    row_lines = []
    for row in texts:
        if draw(st.integers(0, 7)) == 0:
            lines.append("   ")  # blank lines are tolerated anywhere
        lines.append(",".join(row))
        row_lines.append(len(lines))
    if defect == "only_comments":
        lines = ["# nothing here", "", "# still nothing"]
    newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    text = newline.join(lines) + (newline if draw(st.booleans()) else "")
    content = text.encode()
    if draw(st.booleans()):
        content = b"\xef\xbb\xbf" + content
    if defect == "not_utf8":
        marker = newline.join(lines[: row_lines[j] - 1]) + newline
        prefix = b"\xef\xbb\xbf" if content.startswith(b"\xef\xbb\xbf") else b""
        start = len(prefix) + len(marker.encode())
        content = content[:start] + b"\xff" + content[start:]
    if defect == "empty":
        content = draw(st.sampled_from([b"", b"  \n\n", b"\r\n"]))
    duration = (n - 1) * dt if n > 1 else 1.0
    highpass = 1.2 / duration if source == "acceleration" else 0.2
    case = CsvCase(content, source, highpass)
    if defect is None:
        case.rows = [[float(v) for v in row] for row in texts]
    elif defect in ROW_DEFECTS:
        case.error_line, case.error_text = row_lines[j], ROW_DEFECTS[defect]
    elif defect in FIRST_ROW_DEFECTS:
        case.error_line, case.error_text = row_lines[0], FIRST_ROW_DEFECTS[defect]
    elif defect == "step":
        case.error_line, case.error_text = row_lines[1], "is invalid; valid: a number >= 1e-06"
    else:
        case.error_text = FILE_DEFECTS[defect]
        case.error_line = {"header": header_line, "no_rows": header_line}.get(defect)
        if defect == "few_rows":
            case.error_line = row_lines[-1]
    if defect == "text":
        case.error_text = f"column '{header[column]}': expected a number"
    return case


# what the error says about each defect, and (ROW_DEFECTS) that it names the row's line
ROW_DEFECTS = {
    "text": "expected a number",
    "nonfinite": "is not finite",
    "empty_field": "expected a number",
    "fields": "comma-separated fields",
    "repeat": "is not greater than the previous time",
    "backwards": "is not greater than the previous time",
    "gap": "uniformly sampled",
    "jitter": "uniformly sampled",
    "not_utf8": "not UTF-8",
    "beyond": "is invalid; valid: a number >= -",
}
FIRST_ROW_DEFECTS = {"huge": "is invalid; valid: a number >= -10 and <= 10 m"}
FILE_DEFECTS = {
    "header": "not recognised",
    "few_rows": "data rows",
    "no_rows": "no data rows",
    "empty": "is empty",
    "only_comments": "no header found",
}


def _line_count(content: bytes) -> int:
    return content.replace(b"\r\n", b"\n").replace(b"\r", b"\n").count(b"\n") + 1


@settings(BASE, max_examples=100)
@given(case=csv_cases())
def test_csv_files_give_uniform_finite_motion_or_an_error_naming_file_and_line(
    case: CsvCase, tmp_path_factory: pytest.TempPathFactory
) -> None:
    path = tmp_path_factory.getbasetemp() / "mounts.csv"
    path.write_bytes(case.content)
    try:
        motion = load_base_motion_csv(path, highpass_hz=case.highpass_hz)
    except ExcitationFileError as exc:
        message = str(exc)
        prefix = f"base-motion file '{path}'"
        assert message.startswith(prefix) and one_line(message), message
        named = message[len(prefix) :]
        found = re.match(r", line (\d+):", named)
        line = int(found.group(1)) if found else None
        if case.junk:
            assert line is None or 1 <= line <= _line_count(case.content)
            return
        assert case.error_text, f"a valid file was refused: {message}"
        assert case.error_text in message and line == case.error_line, message
        return
    assert not case.error_text, f"accepted a file with a defect ({case.error_text!r})"
    n = motion.time.size
    assert motion.source in ("displacement", "acceleration")
    assert motion.displacement.shape == motion.velocity.shape == (n, 4) and n >= 4
    for arr in (motion.time, motion.displacement, motion.velocity):
        assert np.all(np.isfinite(arr))
    steps = np.diff(motion.time)
    assert np.all(steps > 0)
    spacing = float(np.spacing(np.max(np.abs(motion.time))))
    assert np.max(np.abs(steps - motion.dt)) <= max(1e-6 * motion.dt, 4 * spacing)
    if case.junk:
        return
    rows = np.array(case.rows)
    assert n == len(case.rows) and motion.source == case.source
    assert motion.time[0] == rows[0, 0]  # the grid spans the file's first to last stamp
    assert abs(motion.time[-1] - rows[-1, 0]) <= 4 * spacing + 1e-3 * motion.dt
    if case.source == "displacement":
        assert np.array_equal(motion.displacement, rows[:, 1:])


# ---------------------------------------------------------------- message decoders


def _time(ns: int, malformed: bool = False) -> Time:
    sec, nanosec = divmod(ns, 1_000_000_000)
    if malformed:  # the same instant, nanosec outside [0, 1e9)
        sec, nanosec = sec - 1, nanosec + 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


moderate = st.floats(-0.01, 0.01)
any_float = st.one_of(moderate, moderate, st.floats(), st.sampled_from([math.nan, math.inf, 1e308]))
NAME_SETS = [ACTUATOR_NAMES] * 4 + [
    ("actuator_z", "actuator_x"), ("actuator_x",), ("actuator_x", "actuator_z", "yaw"), (),
    ("ball_x", "ball_y"),
]  # fmt: skip


@dataclass(frozen=True)
class StateCase:
    names: tuple[str, ...]
    position: list[float]
    velocity: list[float]
    delta_ns: int
    malformed: bool

    def message(self, base_ns: int) -> JointState:
        msg = JointState()
        msg.header.stamp = _time(base_ns + self.delta_ns, self.malformed)
        msg.name = list(self.names)
        msg.position = self.position
        msg.velocity = self.velocity
        return msg

    def measured(self) -> tuple[float, float, float, float] | None:
        ok = self.names == ACTUATOR_NAMES and len(self.position) == len(self.velocity) == 2
        values = (*self.position, *self.velocity)
        if not ok or not all(math.isfinite(v) for v in values):
            return None
        return values[0], values[1], values[2], values[3]


deltas = st.one_of(
    st.integers(1, 2_000_000),
    st.integers(1, 2_000_000),
    st.sampled_from([0, -1, -100_000]),
    st.integers(-3_000_000_000, 3_000_000_000),
)
state_cases = st.builds(
    StateCase,
    st.sampled_from(NAME_SETS),
    st.one_of(st.lists(any_float, min_size=2, max_size=2), st.lists(any_float, max_size=3)),
    st.one_of(st.lists(any_float, min_size=2, max_size=2), st.lists(any_float, max_size=3)),
    deltas,
    st.integers(0, 9).map(lambda k: k == 0),
)


@SOME
@given(case=state_cases)
def test_actuator_state_decoder_accepts_exactly_two_finite_named_joints(case: StateCase) -> None:
    msg = case.message(5_000_000_000)
    want = case.measured()
    try:
        got = measured_from_message(msg)
    except ValueError as exc:
        assert want is None and str(exc)
        return
    assert got == want


@dataclass(frozen=True)
class WrenchCase:
    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    delta_ns: int
    malformed: bool

    def message(self, base_ns: int) -> WrenchStamped:
        msg = WrenchStamped()
        msg.header.stamp = _time(base_ns + self.delta_ns, self.malformed)
        f, m = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z = self.force
        m.x, m.y, m.z = self.torque
        return msg

    def command(self) -> tuple[float, float] | None:
        fx, fy, fz = self.force
        planar = fy == 0.0 and all(v == 0.0 for v in self.torque)
        return (fx, fz) if planar and math.isfinite(fx) and math.isfinite(fz) else None


zero_mostly = st.one_of(st.just(0.0), st.just(0.0), st.just(-0.0), any_float)
wrench_cases = st.builds(
    WrenchCase,
    st.tuples(st.floats(-1e6, 1e6) | any_float, zero_mostly, st.floats(-1e6, 1e6) | any_float),
    st.tuples(zero_mostly, zero_mostly, zero_mostly),
    deltas,
    st.integers(0, 9).map(lambda k: k == 0),
)


@SOME
@given(case=wrench_cases)
def test_command_decoder_accepts_exactly_finite_planar_forces(case: WrenchCase) -> None:
    want = case.command()
    try:
        got = command_from_message(case.message(10**9))
    except ValueError as exc:
        assert want is None and str(exc)
        return
    assert got == want


# ------------------------------------------------------------------ nodes in-process


class Recorder:
    """Stands in for a publisher: keeps what would have been sent (messages are reused
    by the nodes, so the fields are copied now)."""

    def __init__(self, fields: Any) -> None:
        self.fields = fields
        self.sent: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.sent.append(self.fields(msg))

    def get_subscription_count(self) -> int:
        return 0


def _ns(t: Any) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


@dataclass
class Nodes:
    controller: Any
    rig: Any
    monitor: Any
    cab: Any
    table: Any
    stage: Any


@pytest.fixture(scope="module")
def nodes(ros_env: dict[str, str]) -> Iterator[Nodes]:
    """One of each node in this process, on the test session's private domain, localhost
    only; the publishers whose output is checked are replaced by recorders."""
    from vib_twin.nodes.cab_seat_sim import MountImuNode
    from vib_twin.nodes.isolation_table_sim import IsolationTableSimNode
    from vib_twin.nodes.joint_rig_sim import JointRigNode
    from vib_twin.nodes.stage_trajectory import StageTrajectoryNode
    from vib_twin.nodes.vibration_monitor import VibrationMonitorNode
    from vib_twin.nodes.yaw_controller import YawControllerNode

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(
            "ROS_AUTOMATIC_DISCOVERY_RANGE",
            ros_env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
        )
        patch.setenv("ROS_DOMAIN_ID", ros_env["ROS_DOMAIN_ID"])
        rclpy.init(domain_id=int(ros_env["ROS_DOMAIN_ID"]))
        made = Nodes(
            YawControllerNode(),
            JointRigNode(),
            VibrationMonitorNode(),
            MountImuNode(),
            IsolationTableSimNode(),
            StageTrajectoryNode(),
        )
        made.controller.wrench_publisher = Recorder(
            lambda m: (_ns(m.header.stamp), m.wrench.force.x, m.wrench.force.y, m.wrench.force.z)
        )
        made.cab.publishers_by_topic = {
            topic: Recorder(lambda m: (_ns(m.header.stamp) if hasattr(m, "header") else -1,
                                       _finite_message(m)))
            for topic in made.cab.publishers_by_topic
        }  # fmt: skip
        made.stage.setpoint_publisher = Recorder(
            lambda m: (_ns(m.header.stamp), tuple(m.position), tuple(m.velocity))
        )
        # the mount stream starts at stamp 0: later examples are relative to its grid
        for mount in range(4):
            made.cab.on_mount(mount, "/cab/mount/imu", _imu(0, 9.80665))
        made.cab.process(time.monotonic())
        assert made.cab.samples == 1
        try:
            yield made
        finally:
            for node in vars(made).values():
                node.destroy_node()
            rclpy.shutdown()


def _finite_message(msg: Any) -> bool:
    """Every float of a message is finite (Imu, JointState, Clock)."""
    numbers: list[float] = []
    for name in ("position", "velocity", "effort"):
        numbers += list(getattr(msg, name, []))
    for name in ("orientation", "angular_velocity", "linear_acceleration"):
        part = getattr(msg, name, None)
        if part is not None:
            numbers += [part.x, part.y, part.z] + ([part.w] if hasattr(part, "w") else [])
    return all(math.isfinite(v) for v in numbers)


def _plausible(a: float) -> bool:
    """An acceleration a node takes (m/s^2): finite and within MAX_ACCELERATION."""
    return math.isfinite(a) and abs(a) <= MAX_ACCELERATION


def _imu(ns: int, z: float, malformed: bool = False, xy: tuple[float, float] = (0.0, 0.0)) -> Imu:
    msg = Imu()
    msg.header.stamp = _time(ns, malformed)
    a = msg.linear_acceleration
    a.x, a.y, a.z = xy[0], xy[1], z
    return msg


def test_bad_messages_are_counted_and_warned_about_at_most_once_a_second(
    nodes: Nodes, capfd: pytest.CaptureFixture[str]
) -> None:
    time.sleep(1.1)  # past any earlier warning's throttle window
    capfd.readouterr()
    bad_state = StateCase(("x",), [0.0], [0.0], 1, False).message(0)
    bad_command = WrenchCase((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), 1, False).message(0)
    before = (nodes.controller.rejected, nodes.rig.rejected, nodes.monitor.rejected,
              nodes.cab.rejected, nodes.table.rejected_count)  # fmt: skip
    start = time.monotonic()
    count = 25
    for k in range(count):
        nodes.controller.on_state(bad_state)
        nodes.rig.on_command(bad_command)
        nodes.monitor.on_imu("/seat/imu", _imu(10**9 + k, math.inf))
        nodes.cab.on_mount(k % 4, "/cab/mount_1/imu", _imu(10**6 * (k + 1), math.nan))
        nodes.table.on_trajectory(JointTrajectory())
    elapsed = time.monotonic() - start
    after = (nodes.controller.rejected, nodes.rig.rejected, nodes.monitor.rejected,
             nodes.cab.rejected, nodes.table.rejected_count)  # fmt: skip
    assert [a - b for a, b in zip(after, before, strict=True)] == [count] * 5
    err = capfd.readouterr().err
    allowed = 1 + math.floor(elapsed / 1.0)  # one per throttle period of 1 s
    for text in (
        "/rig/actuator_state: state ignored: joint names ('x',)",
        "/rig/actuator_wrench: command ignored: non-finite command",
        "/seat/imu: message ignored: non-finite linear_acceleration",
        "/cab/mount_1/imu: sample ignored: non-finite linear_acceleration",
        "ignored a bad trajectory: /xy_stage/trajectory: the trajectory has no points",
    ):
        assert 1 <= err.count(text) <= allowed, (text, err)


@NODES
@given(cases=st.lists(state_cases, min_size=1, max_size=6))
def test_controller_answers_exactly_the_valid_states(nodes: Nodes, cases: list[StateCase]) -> None:
    node = nodes.controller
    reference = controller_from(CONTROLLER_SCHEMA.defaults())
    sent = node.wrench_publisher.sent
    for case in cases:
        last, answered, rejected = node.last_stamp, node.answered, node.rejected
        msg = case.message(max(last, 0))
        ns = max(last, 0) + case.delta_ns
        measured = case.measured()
        expected = None
        if measured is not None and not case.malformed and ns > last:
            fx, fz = reference.command(ns * 1e-9, measured)
            if math.isfinite(fx) and math.isfinite(fz):
                expected = (ns, fx, 0.0, fz)
        count = len(sent)
        node.on_state(msg)
        if expected is None:  # nothing answered, nothing remembered
            assert len(sent) == count and node.last_stamp == last
            assert node.answered == answered and node.rejected == rejected + 1
        else:
            assert sent[count:] == [expected] and node.last_stamp == ns
            assert node.answered == answered + 1 and node.rejected == rejected


@NODES
@given(cases=st.lists(wrench_cases, min_size=1, max_size=6))
def test_rig_takes_only_finite_planar_commands(nodes: Nodes, cases: list[WrenchCase]) -> None:
    node = nodes.rig
    for case in cases:
        before, rejected = node.command, node.rejected
        base = 10**9
        node.on_command(case.message(base))
        want = case.command()
        if want is None or case.malformed:
            assert node.command == before and node.rejected == rejected + 1
        else:
            assert node.command == (base + case.delta_ns, *want)
        # whatever came in, the command the next step would integrate is finite
        assert node.command is None or all(math.isfinite(v) for v in node.command[1:])


@NODES
@given(
    samples=st.lists(
        st.tuples(deltas, any_float, any_float, any_float, st.integers(0, 9).map(lambda k: k == 0)),
        min_size=1,
        max_size=6,
    )
)
def test_monitor_keeps_exactly_the_valid_samples(
    nodes: Nodes, samples: list[tuple[int, float, float, float, bool]]
) -> None:
    node = nodes.monitor
    monitor = node.monitors["/seat/imu"]
    for delta, x, y, z, malformed in samples:
        last = monitor.stamps[-1] if monitor.stamps else 0
        n, rejected = len(monitor.stamps), node.rejected
        in_order = delta > 0 or n == 0  # the first sample may have any stamp
        node.on_imu("/seat/imu", _imu(last + delta, z, malformed, (x, y)))
        valid = not malformed and in_order and all(_plausible(v) for v in (x, y, z))
        if valid:
            assert monitor.stamps[n:] == [last + delta] and monitor.samples[n:] == [(x, y, z)]
        else:
            assert len(monitor.stamps) == n and node.rejected == rejected + 1


@dataclass(frozen=True)
class MountSet:
    """Mount messages of one stamp: ``k`` samples after the stream's last, maybe off the
    grid; per mount a value (None: not sent) and maybe a duplicate."""

    k: int
    off_grid: bool
    values: tuple[float | None, float | None, float | None, float | None]
    duplicate: float | None
    malformed: bool


specific_force = st.one_of(st.floats(9.0, 10.6), st.floats(9.0, 10.6), any_float)
mount_sets = st.builds(
    MountSet,
    st.one_of(st.integers(-2, 6), st.integers(-2, 6), st.sampled_from([40, 5000, 10**12])),
    st.integers(0, 9).map(lambda k: k == 0),
    st.tuples(*[st.one_of(specific_force, specific_force, st.none())] * 4),
    st.one_of(st.none(), specific_force),
    st.integers(0, 19).map(lambda k: k == 0),
)


@NODES
@given(sets=st.lists(mount_sets, min_size=1, max_size=4), order=st.randoms(use_true_random=False))
def test_cab_twin_steps_exactly_the_complete_valid_mount_sets(
    nodes: Nodes, sets: list[MountSet], order: random.Random
) -> None:
    node = nodes.cab
    stream = node.stream
    dt_ns = stream.twin.dt_ns
    last_k, samples, patience = stream.k, node.samples, stream.max_gap
    journal = node.publishers_by_topic[cab_seat.JOINT_TOPIC].sent
    published = len(journal)
    messages = []
    complete: dict[int, set[int]] = {}  # stamp -> mounts with a valid message
    for s in sets:
        stamp = round((last_k + s.k) * dt_ns) + (round(dt_ns / 3) if s.off_grid else 0)
        valid_stamp = not s.off_grid and not s.malformed and s.k > 0
        for mount, value in enumerate(s.values):
            for v in (value, s.duplicate if mount == 0 else None):
                if v is None:
                    continue
                messages.append((mount, _imu(stamp, v, s.malformed)))
                if valid_stamp and _plausible(v):
                    complete.setdefault(stamp, set()).add(mount)
    order.shuffle(messages)  # topics interleave; a set may arrive in any order
    for mount, msg in messages:
        node.on_mount(mount, f"/cab/mount_{mount + 1}/imu", msg)
    node.process(time.monotonic() + 10 * patience)  # every set older than idle_timeout
    stepped, k = [], last_k  # in stamp order, each within idle_timeout of the one before
    for stamp in sorted(stamp for stamp, mounts in complete.items() if len(mounts) == 4):
        if (round(stamp / dt_ns) - k) * stream.twin.dt <= patience:
            stepped.append(stamp)
            k = round(stamp / dt_ns)
    assert node.samples == samples + len(stepped) and not node.pending
    assert np.all(np.isfinite(stream.last_acc))
    if stepped:  # the outputs go on from the last sample, gaps bridged, none repeated
        stamps = [s for s, _ in journal[published:]]
        first = round((last_k + 1) * dt_ns)
        assert stamps == [round(k * dt_ns) for k in range(last_k + 1, stream.k + 1)]
        assert stamps[0] == first and stamps[-1] == stepped[-1]
    else:
        assert len(journal) == published and stream.k == last_k
    assert all(finite for _, finite in journal[published:])


@dataclass(frozen=True)
class TrajectoryCase:
    names: tuple[str, ...]
    increments_ns: list[int]
    positions: list[list[float]]
    velocities: list[list[float]]
    defect: str | None


@st.composite
def trajectory_cases(draw: st.DrawFn) -> TrajectoryCase:
    k = draw(st.integers(2, 6))
    names = ("stage_x", "stage_y")
    increments = draw(st.lists(st.integers(1, 3 * 10**9), min_size=k, max_size=k))
    increments[0] = draw(st.integers(0, 10**9))
    positions = draw(st.lists(st.lists(st.floats(-0.5, 0.5), min_size=2, max_size=2),
                              min_size=k, max_size=k))  # fmt: skip
    velocities = draw(st.lists(st.lists(st.floats(-1, 1), min_size=2, max_size=2),
                               min_size=k, max_size=k))  # fmt: skip
    defect = draw(st.sampled_from([
        None, None, None, "short_accelerations", "unknown_joint", "duplicate_joint",
        "missing_joint", "no_points", "one_point", "short_positions", "short_velocities",
        "nan", "inf", "repeated_time", "nanosec", "far_future", "long_ago",
    ]))  # fmt: skip
    return TrajectoryCase(names, increments, positions, velocities, defect)


def _trajectory_message(case: TrajectoryCase) -> JointTrajectory:
    msg = JointTrajectory()
    names = list(case.names)
    defect = case.defect
    if defect == "unknown_joint":
        names[1] = "stage_z"
    elif defect == "duplicate_joint":
        names[1] = names[0]
    elif defect == "missing_joint":
        names = names[:1]
    msg.joint_names = names
    t = -(10**11) if defect == "long_ago" else 0
    count = {"no_points": 0, "one_point": 1}.get(defect or "", len(case.increments_ns))
    for i in range(count):
        t += case.increments_ns[i]
        if defect == "repeated_time" and i == count - 1:
            t -= case.increments_ns[i]
        if defect == "far_future" and i == count - 1:
            t = (2**31 - 1) * 10**9
        p = JointTrajectoryPoint()
        p.positions = case.positions[i][: len(names)]
        p.velocities = case.velocities[i][: len(names)]
        if defect == "short_positions" and i == 0:
            p.positions = p.positions[:1]
        if defect == "short_velocities" and i == count - 1:
            p.velocities = []
        if defect in ("nan", "inf") and i == count // 2:
            p.positions = [math.nan if defect == "nan" else math.inf, *p.positions[1:]]
        p.accelerations = [0.1] if defect == "short_accelerations" else [0.0] * len(names)
        sec, nanosec = divmod(t, 1_000_000_000)
        if defect == "nanosec" and i == 0:
            sec, nanosec = sec - 1, nanosec + 1_000_000_000
        p.time_from_start = Duration(sec=sec, nanosec=nanosec)
        msg.points.append(p)
    return msg


def _physical(case: TrajectoryCase) -> bool:
    """Whether the stage's reconstructed motion stays on the table (+-20 m) at most as fast
    (10 m/s) and as hard (100 m/s^2) as a stage moves: points 1 ns apart are not."""
    times = np.cumsum(case.increments_ns) * 1e-9
    motion = StageTrajectory(
        case.names, times, case.positions, case.velocities, np.zeros((len(times), 2))
    )
    return bool(
        np.all(np.abs(motion.position) <= 20.0)
        and np.all(motion.peak_speed() <= 10.0 * (1 + 1e-9))
        and np.all(motion.peak_acceleration() <= 100.0 * (1 + 1e-9))
    )


@NODES
@given(case=trajectory_cases())
def test_table_takes_only_a_trajectory_it_can_run(nodes: Nodes, case: TrajectoryCase) -> None:
    node = nodes.table
    node.trajectory_msg, rejected = None, node.rejected_count
    msg = _trajectory_message(case)
    node.on_trajectory(msg)
    valid = case.defect in (None, "short_accelerations") and _physical(case)
    if not valid:
        assert node.trajectory_msg is None and node.rejected_count == rejected + 1
        assert node.rejected.startswith("/xy_stage/trajectory")
        return
    assert node.trajectory_msg is msg and node.rejected_count == rejected
    # what start() builds from it: the run begins and its first sample is finite
    trajectory = isolation_table.trajectory_from_message(msg)
    sim = node.twin.simulation(trajectory)
    assert sim.steps >= 1 and all(np.all(np.isfinite(v)) for v in sim.outputs())


@NODES
@given(
    ticks=st.lists(
        st.tuples(
            st.one_of(
                st.integers(-3, 40), st.integers(-3, 40),
                st.sampled_from([60_002, 60_005, 10**9, 10**9 + 7]),
            ),
            st.integers(0, 9).map(lambda k: k == 0),
        ),
        min_size=1,
        max_size=6,
    )
)  # fmt: skip
def test_stage_follows_the_clock_without_gaps_repeats_or_runaway(
    nodes: Nodes, ticks: list[tuple[int, bool]]
) -> None:
    from vib_twin.nodes.stage_trajectory import MAX_CLOCK_JUMP_S

    node = nodes.stage
    node.next_sample, node.far_clock = 0, None  # as made: each example starts a stream
    sent = node.setpoint_publisher.sent
    max_jump = round(MAX_CLOCK_JUMP_S * 1e9 / node.dt_ns)
    for ahead, malformed in ticks:
        first, far, count = node.next_sample, node.far_clock, len(sent)
        k = first - 1 + ahead  # the sample this /clock is at
        node.on_clock(Clock(clock=_time(round(k * node.dt_ns), malformed)))
        # the rule of the module doc, restated
        if malformed or k < first:
            new: list[int] = []
        elif k - first <= max_jump:
            new = list(range(first, k + 1))
        elif far is not None and far < k <= far + max_jump:
            new = list(range(far, k + 1))
        else:
            new = []
            assert node.far_clock == k
        got = [s for s, _, _ in sent[count:]]
        assert got == [round(j * node.dt_ns) for j in new]
        assert node.next_sample == (new[-1] + 1 if new else first)
        if new:  # each setpoint is the trajectory at its stamp
            q, qd, _ = node.trajectory.evaluate(np.array(got) * 1e-9)
            assert [p for _, p, _ in sent[count:]] == [tuple(row) for row in q]
            assert [v for _, _, v in sent[count:]] == [tuple(row) for row in qd]
    del sent[:]
