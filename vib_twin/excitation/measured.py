"""Measured base motion of the four cab mounts, read from CSV files.

The paper validated its model with accelerometers on the mounts; this module turns such
records (or mount displacements) into the base motion q_i(t) (m) and q'_i(t) (m/s),
i = 1..4 (1 front-left, 2 front-right, 3 rear-left, 4 rear-right).

File format (UTF-8 text, comma separated, whitespace around fields ignored)::

    # optional comment lines before the header
    t,q1,q2,q3,q4        <- s, m: mount displacements   (or)
    t,a1,a2,a3,a4        <- s, m/s^2: mount accelerations
    0.000,0.0,0.0,0.0,0.0
    ...

Time must be strictly increasing and uniformly sampled. Every error names the file and,
where there is one, the 1-based line number in the file (comments and header counted).
"""

from __future__ import annotations

import codecs
import io
import math
import os
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Final

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from vib_twin.config import ParameterKind, ParameterSpec
from vib_twin.excitation.checks import as_real
from vib_twin.excitation.errors import ExcitationError, ExcitationFileError

FloatArray = NDArray[np.float64]

N_MOUNTS: Final = 4
DISPLACEMENT_HEADER: Final = ("t", "q1", "q2", "q3", "q4")
ACCELERATION_HEADER: Final = ("t", "a1", "a2", "a3", "a4")
#: Fewest samples accepted: second-order edge differences need 3, and fewer than 4
#: is certainly not a record.
MIN_SAMPLES: Final = 4
SOURCES: Final = ("displacement", "acceleration")

# The cubic baseline of integrate_acceleration (t^3: a bias drifting linearly, e.g. with
# temperature).
_BASELINE_DEGREE: Final = 3
# Applied forward and backward: the magnitude of order 4, zero phase.
_HIGHPASS_ORDER: Final = 2
# MeasuredBaseMotion holds uniform grids only: every step within this fraction of the
# mean step (float rounding of t0 + k dt stays ~1e-9 even for long records).
_UNIFORM_RTOL_INTERNAL: Final = 1e-6


def _bound(column: str, unit: str, low: float, high: float, typical: float = 0.0) -> ParameterSpec:
    return ParameterSpec(column, ParameterKind.FLOAT, typical, unit, minimum=low, maximum=high)


#: Physical bounds of a file's columns: time in seconds (Unix-epoch stamps of a logger
#: included), a mount base's height within +-10 m (a record over a hill too) and its
#: acceleration within ~100 g; and of its step, sample rates from 1 Hz to 1 MHz.
COLUMN_BOUNDS: Final = {
    "t": _bound("t", "s", -1e10, 1e10),
    **{f"q{i}": _bound(f"q{i}", "m", -10.0, 10.0) for i in range(1, N_MOUNTS + 1)},
    **{f"a{i}": _bound(f"a{i}", "m/s^2", -1000.0, 1000.0) for i in range(1, N_MOUNTS + 1)},
}
STEP_BOUND: Final = _bound("time step", "s", 1e-6, 1.0, 1e-3)

_EXPECTED = (
    f"'{','.join(DISPLACEMENT_HEADER)}' (s, m: mount displacements) or "
    f"'{','.join(ACCELERATION_HEADER)}' (s, m/s^2: mount accelerations)"
)


@dataclass(frozen=True, eq=False)
class MeasuredBaseMotion:
    """Uniformly sampled base motion of the four mounts.

    ``time`` (s, shape (n,)), ``displacement`` (m, (n, 4)), ``velocity`` (m/s, (n, 4));
    ``source`` is what the file held: ``'displacement'`` or ``'acceleration'``.
    The arrays are read-only copies.
    """

    time: FloatArray
    displacement: FloatArray
    velocity: FloatArray
    source: str

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if self.source not in SOURCES:
            raise ExcitationError(
                f"{owner}.source = {self.source!r} is invalid; it must be one of {SOURCES}"
            )
        time = _frozen_copy(self.time)
        if time.ndim != 1 or time.size < 2:
            raise ExcitationError(
                f"{owner}.time has shape {time.shape}; it must be 1-D with at least 2 samples"
            )
        steps = np.diff(time)
        if not (np.all(np.isfinite(time)) and np.all(steps > 0.0)):
            raise ExcitationError(f"{owner}.time must be finite and strictly increasing (s)")
        dt = (time[-1] - time[0]) / (time.size - 1)
        worst = int(np.argmax(np.abs(steps - dt)))
        # Far from t = 0 (epoch stamps: 1.7e9 s) a double cannot hold t0 + k dt to better
        # than its spacing there (2.4e-7 s), so that much scatter is representation, not
        # sampling.
        tolerance = max(_UNIFORM_RTOL_INTERNAL * dt, 4.0 * float(np.spacing(np.max(np.abs(time)))))
        if abs(steps[worst] - dt) > tolerance:
            raise ExcitationError(
                f"{owner}.time is not uniformly sampled: step {worst} is "
                f"{float(steps[worst])!r} s against the mean step {float(dt)!r} s "
                f"(relative tolerance {_UNIFORM_RTOL_INTERNAL:g}, or 4 spacings of a double "
                "at the largest time)"
            )
        object.__setattr__(self, "time", time)
        for name, unit in (("displacement", "m"), ("velocity", "m/s")):
            arr = _frozen_copy(getattr(self, name))
            if arr.shape != (time.size, N_MOUNTS):
                raise ExcitationError(
                    f"{owner}.{name} has shape {arr.shape}; it must be "
                    f"({time.size}, {N_MOUNTS}) (samples, mounts), in {unit}"
                )
            if not np.all(np.isfinite(arr)):
                raise ExcitationError(f"{owner}.{name} must be finite ({unit})")
            object.__setattr__(self, name, arr)

    @property
    def dt(self) -> float:
        """Sample step (s)."""
        return float((self.time[-1] - self.time[0]) / (self.time.size - 1))

    @property
    def duration(self) -> float:
        """Time from first to last sample (s)."""
        return float(self.time[-1] - self.time[0])


def _frozen_copy(values: npt.ArrayLike) -> FloatArray:
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


def _check_positive(name: str, value: float, unit: str) -> None:
    x = as_real(value)
    if x is None or not math.isfinite(x) or x <= 0.0:
        raise ExcitationError(
            f"{name} = {value!r} is invalid; it must be a finite number > 0 {unit}"
        )


# ----------------------------------------------------------------------- integration


def integrate_acceleration(
    acceleration: npt.ArrayLike, dt: float, *, highpass_hz: float = 0.2
) -> tuple[FloatArray, FloatArray]:
    """Displacement (m) and velocity (m/s) from acceleration (m/s^2) sampled every dt (s).

    Time runs along axis 0 (shape (n,) or (n, channels)). Integration constants, sensor
    bias and drift are unobservable from acceleration, so the result is the dynamic
    motion above ``highpass_hz``, with zero mean:

    1. integrate twice with the trapezoidal rule, starting from zero;
    2. subtract from the displacement its least-squares cubic in t (and the cubic's
       derivative from the velocity, keeping v = dx/dt): the unknown initial displacement
       and velocity, a constant bias (t^2) and a linearly drifting bias (t^3) go exactly.
       The fit is made on displacement: a trend fitted to the acceleration also takes part
       of the signal, which integrated twice grows as t^3;
    3. zero-phase 2nd-order Butterworth high-pass at ``highpass_hz`` (scipy ``filtfilt``)
       on displacement and velocity alike, for the drift left by integrated noise, with
       Gustafsson's edge conditions (``method='gust'``): at a cut-off this low the edge
       transient dominates the error, and it is smaller than with mirror padding.

    The default 0.2 Hz is a decade below the 2-4 Hz tractor body modes and well below the
    cab mount modes, so those pass unchanged, while drift with periods above ~5 s goes.
    Slower motion goes with it: at 4.4 km/h the paper's 4.75 m-pitch bumps excite
    ~0.26 Hz, which accelerometers cannot give back without a lower cut-off and a longer
    record. The first and last ~1/highpass_hz seconds are the least accurate.
    """
    _check_positive("dt", dt, "s")
    _check_positive("highpass_hz", highpass_hz, "Hz")
    acc = np.asarray(acceleration, dtype=np.float64)
    if acc.ndim not in (1, 2) or acc.shape[0] < MIN_SAMPLES:
        raise ExcitationError(
            f"acceleration has shape {acc.shape}; it must be (n,) or (n, channels) with "
            f"n >= {MIN_SAMPLES}"
        )
    if not np.all(np.isfinite(acc)):
        raise ExcitationError("acceleration must be finite (m/s^2)")
    nyquist = 0.5 / dt
    if highpass_hz >= nyquist:
        raise ExcitationError(
            f"highpass_hz = {highpass_hz!r} is invalid; it must be below the Nyquist "
            f"frequency {nyquist:.6g} Hz of dt = {dt!r} s"
        )
    # imported here: scipy.signal is most of the start-up of every vib-twin verb otherwise
    from scipy import signal  # type: ignore[import-untyped, unused-ignore]
    from scipy.integrate import cumulative_trapezoid  # type: ignore[import-untyped, unused-ignore]

    n = acc.shape[0]
    vel = np.asarray(cumulative_trapezoid(acc, dx=dt, axis=0, initial=0.0), dtype=np.float64)
    disp = np.asarray(cumulative_trapezoid(vel, dx=dt, axis=0, initial=0.0), dtype=np.float64)

    # Baseline in a time scaled to [-1, 1] so the normal equations stay well conditioned.
    half = 0.5 * (n - 1) * dt
    tau = np.linspace(-1.0, 1.0, n)
    basis = np.vander(tau, _BASELINE_DEGREE + 1, increasing=True)
    d_basis = np.zeros_like(basis)
    for k in range(1, _BASELINE_DEGREE + 1):
        d_basis[:, k] = k * tau ** (k - 1) / half
    coef = np.linalg.lstsq(basis, disp, rcond=None)[0]
    disp = disp - basis @ coef
    vel = vel - d_basis @ coef

    b, a = signal.butter(_HIGHPASS_ORDER, highpass_hz, btype="highpass", fs=1.0 / dt)
    disp_hp = np.asarray(signal.filtfilt(b, a, disp, axis=0, method="gust"), dtype=np.float64)
    vel_hp = np.asarray(signal.filtfilt(b, a, vel, axis=0, method="gust"), dtype=np.float64)
    return disp_hp, vel_hp


class CausalDoubleIntegrator:
    """Displacement and velocity from acceleration, causally, for live streams.

    Per channel x'' + 2 zeta w x' + w^2 x = a (w = 2 pi ``highpass_hz``, zeta = 1/sqrt 2):
    the true displacement a / s^2 seen through a 2nd-order Butterworth high-pass, so a
    constant bias gives a constant offset (no drift) and motion well above the cut-off passes
    unchanged. The recursion is the exact discretisation for acceleration varying linearly
    between samples (first-order hold, Van Loan's matrix exponential), the assumption the
    twin's own time stepping makes. It starts from rest; offline, the zero-phase
    ``integrate_acceleration`` is better (no phase lag below ~1 Hz, no start transient), but
    a live twin can only look back.
    """

    def __init__(self, dt: float, highpass_hz: float, channels: int) -> None:
        _check_positive("dt", dt, "s")
        _check_positive("highpass_hz", highpass_hz, "Hz")
        if highpass_hz >= 0.5 / dt:
            raise ExcitationError(
                f"highpass_hz = {highpass_hz!r} is not below the Nyquist frequency "
                f"{0.5 / dt:.6g} Hz of dt = {dt!r} s"
            )
        from scipy.linalg import expm  # type: ignore[import-untyped, unused-ignore]

        w = 2.0 * math.pi * highpass_hz
        a = np.array([[0.0, 1.0], [-w * w, -math.sqrt(2.0) * w]])
        block = np.zeros((4, 4))
        block[:2, :2] = a * dt
        block[1, 2] = dt  # input enters the velocity equation
        block[2, 3] = 1.0
        e = np.asarray(expm(block), dtype=np.float64)
        self.transition = e[:2, :2]
        self.hold = e[:2, 2]  # response to the sample at the start of the step
        self.ramp = e[:2, 3]  # response to the change over the step
        self.state = np.zeros((2, channels))
        self.last: FloatArray | None = None

    def step(self, acceleration: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Feed the next sample (m/s^2, one per channel); (displacement, velocity) now."""
        acc = np.asarray(acceleration, dtype=np.float64)
        if self.last is not None:
            self.state = (
                self.transition @ self.state
                + np.outer(self.hold, self.last)
                + np.outer(self.ramp, acc - self.last)
            )
        self.last = acc
        return self.state[0].copy(), self.state[1].copy()


def integrate_acceleration_causal(
    acceleration: npt.ArrayLike, dt: float, *, highpass_hz: float = 0.2
) -> tuple[FloatArray, FloatArray]:
    """:class:`CausalDoubleIntegrator` over a whole record (n, channels): what a live twin
    computes sample by sample, for comparing a file with a stream."""
    acc = np.asarray(acceleration, dtype=np.float64)
    integrator = CausalDoubleIntegrator(dt, highpass_hz, acc.shape[1])
    disp, vel = np.empty_like(acc), np.empty_like(acc)
    for k in range(acc.shape[0]):
        disp[k], vel[k] = integrator.step(acc[k])
    return disp, vel


# ------------------------------------------------------------------------ CSV reader


@dataclass(frozen=True)
class _Table:
    name: str  # file name as given, for messages
    header: tuple[str, ...]
    lines: tuple[int, ...]  # file line number of each data row
    values: FloatArray  # (rows, 5)
    time_rounding: FloatArray  # (rows,) s, rounding bound of each printed time stamp


def _fail(name: str, line: int | None, message: str) -> ExcitationFileError:
    where = f"base-motion file '{name}'" + ("" if line is None else f", line {line}")
    return ExcitationFileError(f"{where}: {message}")


def _shorten(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _read_table(path: str | os.PathLike[str]) -> _Table:
    name = os.fspath(path)
    try:
        raw = Path(name).read_bytes()
    except FileNotFoundError:
        raise _fail(name, None, "no such file") from None
    except IsADirectoryError:
        raise _fail(name, None, "is a directory, not a CSV file") from None
    except OSError as exc:
        raise _fail(name, None, f"cannot be read ({exc.strerror})") from exc
    if not raw.strip():
        raise _fail(
            name,
            None,
            f"is empty ({len(raw)} bytes); expected a header {_EXPECTED} followed by data rows",
        )
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        # the codec counts from after a BOM it removed
        bad = exc.start + (len(codecs.BOM_UTF8) if raw.startswith(codecs.BOM_UTF8) else 0)
        head = raw[:bad]  # lines end in \n, \r\n or \r, as below
        bad_line = head.count(b"\n") + head.count(b"\r") - head.count(b"\r\n") + 1
        raise _fail(name, bad_line, f"is not UTF-8 text (byte 0x{raw[bad]:02x})") from None
    # Universal newlines: \n, \r\n and \r all end a line, as editors count them.
    lines = io.StringIO(text, newline=None).read().split("\n")
    if lines[-1] == "":
        lines.pop()  # the final newline ends the last line; it does not start another

    header: tuple[str, ...] | None = None
    header_line = 0
    rows: list[list[float]] = []
    row_lines: list[int] = []
    rounding: list[float] = []
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        if not stripped:
            continue  # blank lines carry nothing; tolerated anywhere
        if header is None:
            if stripped.startswith("#"):
                continue
            header = tuple(field.strip() for field in stripped.split(","))
            header_line = number
            if header not in (DISPLACEMENT_HEADER, ACCELERATION_HEADER):
                raise _fail(
                    name,
                    number,
                    f"header '{stripped}' (columns {list(header)}) is "
                    f"not recognised; expected exactly {_EXPECTED}",
                )
            continue
        fields = [field.strip() for field in stripped.split(",")]
        if len(fields) != len(header):
            raise _fail(
                name,
                number,
                f"expected {len(header)} comma-separated fields "
                f"({','.join(header)}), found {len(fields)}: "
                f"'{_shorten(stripped)}'",
            )
        row: list[float] = []
        for column, field in zip(header, fields, strict=True):
            try:
                value = float(field)
            except ValueError:
                raise _fail(
                    name, number, f"column '{column}': expected a number, found '{_shorten(field)}'"
                ) from None
            if not math.isfinite(value):
                raise _fail(
                    name,
                    number,
                    f"column '{column}': value '{field}' is not finite; "
                    "NaN and infinity are not allowed",
                )
            row.append(value)
        rows.append(row)
        row_lines.append(number)
        rounding.append(_stamp_rounding(fields[0]))

    if header is None:
        raise _fail(
            name,
            None,
            f"no header found ({len(lines)} lines, all comments or blank); expected {_EXPECTED}",
        )
    if not rows:
        raise _fail(name, header_line, f"no data rows after the header '{','.join(header)}'")
    if len(rows) < MIN_SAMPLES:
        raise _fail(
            name,
            row_lines[-1],
            f"only {len(rows)} data rows (lines "
            f"{row_lines[0]}-{row_lines[-1]}); at least "
            f"{MIN_SAMPLES} samples are needed",
        )
    table = _Table(
        name,
        header,
        tuple(row_lines),
        np.array(rows, dtype=np.float64),
        np.array(rounding, dtype=np.float64),
    )
    _check_bounds(table)
    return table


def _within(bound: ParameterSpec, values: FloatArray) -> NDArray[np.bool_]:
    low, high = bound.minimum, bound.maximum
    assert low is not None and high is not None  # every bound here has both
    return (values >= low) & (values <= high)


def _check_bounds(table: _Table) -> None:
    """Every value within its column's physical bounds, else the first one outside them
    (in file order) is named with its line, as the schema names a parameter."""
    inside = np.column_stack(
        [_within(COLUMN_BOUNDS[c], table.values[:, j]) for j, c in enumerate(table.header)]
    )
    if not inside.all():
        i, j = (int(k) for k in np.argwhere(~inside)[0])
        bound = COLUMN_BOUNDS[table.header[j]]
        raise _fail(
            table.name,
            table.lines[i],
            f"column {bound.name} = {float(table.values[i, j])!r} is invalid; "
            f"valid: {bound.valid_range()}",
        )


def _stamp_rounding(text: str) -> float:
    """Rounding bound of a printed time stamp (s): half a unit in its last printed digit,
    and at least the spacing of a double at its value (what parsing it can add)."""
    value = abs(float(text))
    try:
        exponent = Decimal(text).as_tuple().exponent
    except InvalidOperation:  # float() accepted it, so only exotic spellings end here
        exponent = None
    printed = 0.0
    if isinstance(exponent, int):
        # "0e500" is a zero good to 1e500: no bound at all (capped at half a step later)
        printed = 0.5 * 10.0**exponent if exponent < 308 else math.inf
    return max(printed, float(np.spacing(value)))


def _uniform_time(table: _Table, dt_rtol: float) -> FloatArray:
    """Checked time column, returned as the exact uniform grid it stands for."""
    t = table.values[:, 0]
    steps = np.diff(t)
    back = np.flatnonzero(steps <= 0.0)
    if back.size:
        i = int(back[0]) + 1
        raise _fail(
            table.name,
            table.lines[i],
            f"time {float(t[i])!r} s is not greater than the previous time "
            f"{float(t[i - 1])!r} s (line {table.lines[i - 1]}); time must be "
            "strictly increasing",
        )
    step = float(np.median(steps))
    if not _within(STEP_BOUND, np.array([step]))[0]:
        raise _fail(
            table.name,
            table.lines[1],
            f"time step {step!r} s is invalid; valid: {STEP_BOUND.valid_range()} "
            "(sample rates of 1 Hz to 1 MHz); time must be in seconds",
        )
    # Text stamps are no better than their digits, but never off by half a step.
    rounding = np.minimum(table.time_rounding[:-1] + table.time_rounding[1:], 0.5 * step)
    allowed = dt_rtol * step + rounding
    off = np.flatnonzero(np.abs(steps - step) > allowed)
    if off.size:
        i = int(off[0]) + 1
        raise _fail(
            table.name,
            table.lines[i],
            f"time step {steps[i - 1]:.9g} s (from t = {float(t[i - 1])!r} s on line "
            f"{table.lines[i - 1]} to t = {float(t[i])!r} s) differs from the file's "
            f"step {step:.9g} s by more than {float(allowed[i - 1]):.3g} s (dt_rtol = "
            f"{dt_rtol:g} of a step plus the stamps' rounding); time must be uniformly "
            "sampled (a gap, repeat or rate change?)",
        )
    # The rows passed, so any residual scatter is timestamp rounding: use the exact grid.
    n = t.size
    grid: FloatArray = t[0] + (t[-1] - t[0]) / (n - 1) * np.arange(n, dtype=np.float64)
    return grid


DRIFT_REMOVAL: Final = ("zero_phase", "causal")


def load_base_motion_csv(
    path: str | os.PathLike[str],
    *,
    highpass_hz: float = 0.2,
    dt_rtol: float = 1e-6,
    drift_removal: str = "zero_phase",
) -> MeasuredBaseMotion:
    """Read mount base motion from a CSV file (format in the module docstring).

    Displacement files (``t,q1..q4``): velocity by second-order central differences
    (``np.gradient``, second-order one-sided at the ends). Acceleration files
    (``t,a1..a4``): displacement and velocity by :func:`integrate_acceleration` with
    ``highpass_hz``; the record must then last at least 1 / highpass_hz.

    ``dt_rtol``: each time step may differ from the median step by this fraction plus
    the rounding of its two printed stamps (half a unit in their last digit each, capped
    at half a step, so a dropped or repeated sample is caught however coarsely they are
    printed). The accepted time column is replaced by the exact uniform grid from its
    first to its last value.

    ``drift_removal`` (acceleration files): ``zero_phase`` (:func:`integrate_acceleration`)
    or ``causal`` (:class:`CausalDoubleIntegrator`, what the live twin does with a stream).
    """
    _check_positive("highpass_hz", highpass_hz, "Hz")
    if drift_removal not in DRIFT_REMOVAL:
        raise ExcitationError(
            f"drift_removal = {drift_removal!r}; valid: {', '.join(DRIFT_REMOVAL)}"
        )
    _check_positive("dt_rtol", dt_rtol, "(relative)")
    table = _read_table(path)
    time = _uniform_time(table, dt_rtol)
    dt = float((time[-1] - time[0]) / (time.size - 1))
    data = table.values[:, 1:]
    if table.header == DISPLACEMENT_HEADER:
        # within the columns' and the step's bounds, nothing computed here can overflow
        velocity = np.asarray(np.gradient(data, dt, axis=0, edge_order=2), dtype=np.float64)
        return MeasuredBaseMotion(time, data, velocity, "displacement")

    duration = float(time[-1] - time[0])
    first, last = table.lines[0], table.lines[-1]
    if duration < 1.0 / highpass_hz:
        raise _fail(
            table.name,
            last,
            f"acceleration record lasts {duration:.6g} s (lines {first}-{last}); "
            f"drift removal with highpass_hz = {highpass_hz!r} needs at least "
            f"1 / highpass_hz = {1.0 / highpass_hz:.6g} s: use a longer record or "
            "a higher highpass_hz",
        )
    if highpass_hz >= 0.5 / dt:
        raise _fail(
            table.name,
            None,
            f"highpass_hz = {highpass_hz!r} is not below the Nyquist frequency "
            f"{0.5 / dt:.6g} Hz of the file's step {dt:.6g} s",
        )
    integrate = (
        integrate_acceleration if drift_removal == "zero_phase" else integrate_acceleration_causal
    )
    displacement, velocity = integrate(data, dt, highpass_hz=highpass_hz)
    return MeasuredBaseMotion(time, displacement, velocity, "acceleration")


# ------------------------------------------------------------------------ resampling


def resample(motion: MeasuredBaseMotion, dt: float) -> MeasuredBaseMotion:
    """``motion`` on the uniform step ``dt`` (s) from its first sample, by linear
    interpolation of displacement and velocity; the last sample is at or before the
    original end.

    No anti-alias filter: when coarsening a lot, content above 0.5 / dt folds back
    (little in displacement, whose spectrum falls as 1/f^2 against acceleration).
    """
    _check_positive("dt", dt, "s")
    # The small tolerance keeps an end time that is a multiple of dt despite rounding.
    n = int(math.floor(motion.duration / dt * (1.0 + 1e-12) + 1e-9)) + 1
    if n < 2:
        raise ExcitationError(
            f"dt = {dt!r} s is invalid for a record of {motion.duration:.6g} s; it must be "
            "at most the record duration"
        )
    # np.interp holds the end value if rounding puts the last time a hair past the data.
    time = motion.time[0] + dt * np.arange(n, dtype=np.float64)
    columns = range(N_MOUNTS)
    displacement = np.column_stack(
        [np.interp(time, motion.time, motion.displacement[:, i]) for i in columns]
    )
    velocity = np.column_stack(
        [np.interp(time, motion.time, motion.velocity[:, i]) for i in columns]
    )
    return MeasuredBaseMotion(time, displacement, velocity, motion.source)
