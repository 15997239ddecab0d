"""The run page's identification section: the modes ``vib-twin identify`` finds in the
record against the model's own.

The same identification as the command's (:func:`~vib_twin.analysis.identify_bag.read_channels`
then :func:`~vib_twin.analysis.identification.identify`: the IMU topics, the twin's recorded
excitation, the band from the schema's default modes), drawn three ways: the stabilisation
diagram (every pole in the band per model order, the stable ones filled), the FRFs of the
outputs from the recorded input with their multiple coherence (H1 = G_yu G_uu^-1 over all
inputs; output-only: the outputs' PSDs), and a table of the identified modes paired with the
model's by |s| (the pole an identification estimates, not the undamped frequency): frequency
error, damping, and the MAC of the identified shape with the model's at the same sensors
(channels weighted by 1 / their r.m.s.: a MAC over m/s^2 and rad/s). A record the
identification refuses (too short, no IMU) gets the section saying why, its panels empty.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.identification import (
    ComplexArray,
    FloatArray,
    Identification,
    IdentificationError,
    identify,
    real_shape,
)
from vib_twin.analysis.identify_bag import (
    EXCITATIONS,
    Channels,
    default_band,
    imu_topics,
    read_channels,
)
from vib_twin.analysis.report_model import (
    NOT_AVAILABLE,
    FigureSpec,
    Line,
    Marker,
    MarkerKind,
    Panel,
    PanelKind,
    Section,
    Table,
)
from vib_twin.analysis.report_panels import empty_panel, psd_line, psd_panel
from vib_twin.bag.reader import Bag
from vib_twin.models.constants import STANDARD_GRAVITY
from vib_twin.models.modes import Mode
from vib_twin.systems import load_values
from vib_twin.systems.base import TwinSystem

KEY = "identification"
TITLE = "Modes identified from the record"
FRF_SECONDS = 4.0  # Welch segment of the FRFs: 0.25 Hz, as the run's PSDs, if long enough
AVERAGES_PER_INPUT = 8  # a noise output's multiple coherence: 1 / 8 in expectation
COLUMNS = ("mode", "f identified (Hz)", "σ f (Hz)", "ζ identified", "σ ζ", "model mode",
           "model |s|/2π (Hz)", "model ζ", "Δf %", "MAC")  # fmt: skip


@dataclass(frozen=True)
class ModelPole:
    """A model mode as an identification sees it: |s| / 2 pi, zeta, the complex shape at
    the sensors (None: not known for this twin)."""

    label: str
    frequency_hz: float
    damping_ratio: float
    shape: dict[str, complex] | None


def _cab_sensor_shapes(values: Mapping[str, Any]) -> list[tuple[complex, dict[str, complex]]]:
    """The cab's poles s (upper half plane) and their shapes at the IMU channels, linearised
    about rest: an accelerometer rolled r and pitched p reads (-g p, g r, z''), its gyro
    (r', p', 0); both IMUs ride the cab's roll and pitch (``imu_specific_force``)."""
    from vib_twin.systems.cab_seat import CAB_IMU_TOPIC, SEAT_IMU_TOPIC, CabSeatTwin

    model = CabSeatTwin(values).model
    out = []
    g = STANDARD_GRAVITY
    for s, (z, roll, pitch, seat) in _state_poles(
        model.mass_matrix, model.damping_matrix, model.stiffness_matrix
    ):
        shape: dict[str, complex] = {}
        for topic, vertical in ((CAB_IMU_TOPIC, z), (SEAT_IMU_TOPIC, seat)):
            shape.update({f"{topic} x": -g * pitch, f"{topic} y": g * roll,
                          f"{topic} z": s * s * vertical, f"{topic} gyro x": s * roll,
                          f"{topic} gyro y": s * pitch, f"{topic} gyro z": 0j})  # fmt: skip
        out.append((s, shape))
    return out


def _table_sensor_shapes(values: Mapping[str, Any]) -> list[tuple[complex, dict[str, complex]]]:
    """The table's poles with the stage stopped where ``system.modes`` stops it (the move's
    end) and their shapes at /table/imu, linearised about rest: the specific force
    R^T (x'' + g e_z) reads (x'' - g pitch, y'' + g roll, z''), the gyro the rotation rates."""
    from vib_twin.systems.isolation_table import TABLE_IMU_TOPIC, IsolationTableTwin

    twin = IsolationTableTwin(values)
    trajectory = twin.planned_trajectory()
    m, c, k = twin.model(trajectory).stopped_matrices(trajectory.position[-1])
    g, imu = STANDARD_GRAVITY, TABLE_IMU_TOPIC
    out = []
    for s, (x, y, z, roll, pitch, yaw) in _state_poles(m, c, k):
        shape = {f"{imu} x": s * s * x - g * pitch, f"{imu} y": s * s * y + g * roll,
                 f"{imu} z": s * s * z, f"{imu} gyro x": s * roll, f"{imu} gyro y": s * pitch,
                 f"{imu} gyro z": s * yaw}  # fmt: skip
        out.append((s, shape))
    return out


def _state_poles(m: FloatArray, c: FloatArray, k: FloatArray) -> list[tuple[complex, ComplexArray]]:
    """The poles s in the upper half plane of M q'' + C q' + K q = 0 and their q shapes."""
    import scipy.linalg

    n = m.shape[0]
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    lam, vec = scipy.linalg.eig(a)
    return [(complex(lam[j]), vec[:n, j]) for j in np.flatnonzero(lam.imag > 0)]


SENSOR_SHAPES: dict[str, Callable[[Mapping[str, Any]], list[tuple[complex, dict[str, complex]]]]]
SENSOR_SHAPES = {"cab_seat": _cab_sensor_shapes, "isolation_table": _table_sensor_shapes}


def model_poles(system: TwinSystem, values: Mapping[str, Any]) -> list[ModelPole]:
    """The oscillatory modes of the twin at ``values``, by |s|; shapes where known."""
    shaped = SENSOR_SHAPES.get(system.name.value)
    poles = shaped(values) if shaped else []
    out = []
    for mode in system.modes(dict(values)):
        if not mode.oscillatory or mode.damped_frequency_hz is None:
            continue
        hz, zeta = _pole(mode)
        shape = None
        if poles:
            s, shape = min(poles, key=lambda p: abs(abs(p[0]) / (2 * math.pi) - hz))
        out.append(ModelPole(mode.dominant, hz, zeta, shape))
    return sorted(out, key=lambda p: p.frequency_hz)


def _pole(mode: Mode) -> tuple[float, float]:
    zeta = mode.damping_ratio or 0.0
    assert mode.damped_frequency_hz is not None
    return mode.damped_frequency_hz / math.sqrt(1.0 - zeta * zeta), zeta


def shape_mac(identified: Mapping[str, float], model: Mapping[str, complex], ch: Channels) -> float:
    """MAC over the identified channels, each weighted by 1 / its r.m.s.; the model's complex
    shape made real as the identified one is (rotated to its largest component)."""
    names = [n for n in identified if n in model]
    if not names:
        return math.nan
    w = np.array([1.0 / float(np.std(ch.y[:, ch.names.index(n)])) for n in names])
    got = np.array([identified[n] for n in names]) * w
    want = real_shape(np.array([model[n] for n in names], dtype=complex)) * w
    den = float(got @ got) * float(want @ want)
    return float(got @ want) ** 2 / den if den > 0 else math.nan


def frf_segment(samples: int, fs: float, inputs: int) -> int:
    """Welch segment of the FRFs: FRF_SECONDS, shortened so that the record gives at least
    AVERAGES_PER_INPUT averages per input (50 % overlap): the multiple coherence of an
    output unrelated to m inputs over n_d averages is m / n_d in expectation."""
    most = int(2 * samples / (AVERAGES_PER_INPUT * inputs + 1))
    return max(8, min(int(round(FRF_SECONDS * fs)), most))


def frf(ch: Channels) -> tuple[FloatArray, ComplexArray, FloatArray]:
    """Frequencies, H1 (f, outputs, inputs) = G_yu G_uu^-1 and the outputs' multiple
    coherence G_yu G_uu^-1 G_uy / G_yy, from Welch cross-spectra of the decimated channels."""
    assert ch.u is not None
    y, u, fs = ch.y, ch.u, ch.rate_hz
    nper = frf_segment(y.shape[0], fs, u.shape[1])

    def csd(a: FloatArray, b: FloatArray) -> tuple[FloatArray, ComplexArray]:
        f, g = scipy.signal.csd(a[:, :, None], b[:, None, :], fs=fs, nperseg=nper, axis=0)
        return f, g  # (f, a, b): the frequencies along the axis the samples were

    f, guu = csd(u, u)
    _, gyu = csd(y, u)
    gyy = np.array([scipy.signal.welch(y[:, j], fs=fs, nperseg=nper)[1] for j in range(y.shape[1])])
    h = np.einsum("fyu,fuv->fyv", gyu, np.linalg.pinv(guu))
    explained = np.einsum("fyu,fyu->fy", h, gyu.conj()).real
    coherence = explained / np.where(gyy.T > 0, gyy.T, np.inf)
    return f, h, np.clip(coherence, 0.0, 1.0)


def _markers(ident: Identification | None, poles: Sequence[ModelPole]) -> tuple[Marker, ...]:
    marks = [Marker(p.frequency_hz, f"model {p.label} {p.frequency_hz:.4g} Hz", MarkerKind.MODEL)
             for p in poles]  # fmt: skip
    if ident is not None:
        marks += [Marker(m.frequency_hz, f"identified {m.frequency_hz:.4g} Hz", MarkerKind.EVENT)
                  for m in ident.modes]  # fmt: skip
    return tuple(marks)


def _stabilisation(ident: Identification, band: tuple[float, float]) -> Panel:
    stable = [p for p in ident.poles if p.stable]
    other = [p for p in ident.poles if not p.stable]
    lines = tuple(
        Line(np.array([p.frequency_hz for p in ps]), np.array([float(p.order) for p in ps]), label)
        for ps, label in ((other, "pole"), (stable, "stable pole"))
    )
    return Panel(
        f"Stabilisation diagram, {band[0]:.3g}-{band[1]:.3g} Hz ({ident.method.split(';')[0]})",
        "frequency (Hz)", "model order", lines, kind=PanelKind.SCATTER,
    )  # fmt: skip


def _spectra(
    ch: Channels, band: tuple[float, float], marks: tuple[Marker, ...]
) -> tuple[Panel, Panel]:
    if ch.u is None:
        lines = tuple(psd_line(ch.y[:, j], ch.rate_hz, n, band[1]) for j, n in enumerate(ch.names))
        return (
            psd_panel("Output PSDs (output-only: no recorded excitation)", "PSD (unit^2/Hz)",
                      lines, marks),  # fmt: skip
            empty_panel("Coherence", "frequency (Hz)", "coherence",
                        "output-only: the bag records no excitation, so no FRF or coherence"),
        )  # fmt: skip
    f, h, coh = frf(ch)
    keep = (f >= band[0] / 2) & (f <= band[1])
    fk = f[keep]
    frf_lines = tuple(Line(fk, np.abs(h[keep, j, 0]), n) for j, n in enumerate(ch.names))
    coh_lines = tuple(Line(fk, coh[keep, j], n) for j, n in enumerate(ch.names))
    inputs = ch.u.shape[1]
    nper = frf_segment(ch.y.shape[0], ch.rate_hz, inputs)
    averages = int(2 * ch.y.shape[0] / nper) - 1
    note = (
        f"Welch segments of {nper / ch.rate_hz:.3g} s ({ch.rate_hz / nper:.3g} Hz), {averages} "
        f"averages: an output unrelated to the {inputs} inputs shows a coherence of about "
        f"{inputs / averages:.2g}"
    )
    return (
        psd_panel(f"FRFs |H1| from input 1 of {inputs} (all inputs in G_uu)",
                  "|H| (output unit / input unit)", frf_lines, marks),
        Panel("Multiple coherence of each output with the inputs", "frequency (Hz)",
              "coherence", coh_lines, marks, logx=True, note=note),
    )  # fmt: skip


def mode_table(
    ident: Identification, poles: Sequence[ModelPole], ch: Channels
) -> tuple[tuple[str, ...], ...]:
    rows = []
    for i, m in enumerate(ident.modes):
        p = min(poles, key=lambda q: abs(q.frequency_hz - m.frequency_hz)) if poles else None
        mac = shape_mac(m.shape, p.shape, ch) if p is not None and p.shape else math.nan
        err = 100.0 * (m.frequency_hz / p.frequency_hz - 1.0) if p is not None else math.nan
        rows.append((
            str(i + 1), f"{m.frequency_hz:.4f}", _num(m.frequency_std_hz, ".2g"),
            f"{m.damping_ratio:.4f}", _num(m.damping_std, ".2g"),
            p.label if p is not None else NOT_AVAILABLE,
            _num(p.frequency_hz if p else math.nan, ".4f"),
            _num(p.damping_ratio if p else math.nan, ".4f"), _num(err, "+.3f"), _num(mac, ".3f"),
        ))  # fmt: skip
    return tuple(rows)


def _num(value: float, spec: str) -> str:
    return format(value, spec) if math.isfinite(value) else NOT_AVAILABLE


def identification_section(bag: Bag, system: TwinSystem, values: Mapping[str, Any]) -> Section:
    """The section of ``bag``'s page; ``values``: the run's parameters (the model compared)."""
    name = system.name.value
    default_modes = system.modes(load_values(system, None, {}))
    band = default_band([m.frequency_hz for m in default_modes if m.frequency_hz])
    poles = model_poles(system, values)
    marks = _markers(None, poles)
    caption = (
        f"vib-twin identify's modes in {band[0]:.3g}-{band[1]:.3g} Hz (the band of the twin's "
        "default modes); dotted: the model's |s|/2π, dash-dotted: the identified frequencies."
    )
    try:
        ch = read_channels(bag, imu_topics(bag, None), band, EXCITATIONS.get(name))
        ident = identify(ch.y, ch.rate_hz, band, ch.names, ch.u)
    except (IdentificationError, AnalysisError) as exc:
        # the reason alone, no empty figure: a PNG of three blank panels says nothing more
        return Section(KEY, TITLE, (), notes=(f"no identification: {exc}",))
    marks = _markers(ident, poles)
    frf_panel, coherence = _spectra(ch, band, marks)
    figure = FigureSpec(
        KEY, "Identification", caption, (_stabilisation(ident, band), frf_panel, coherence)
    )
    notes = [f"{ident.method}; decimated to {ident.rate_hz:g} Hz, {ident.block_rows} block rows; "
             f"channels {', '.join(ch.names)}."]  # fmt: skip
    if not ident.modes:
        notes.append(f"no stable mode in {band[0]:.3g}-{band[1]:.3g} Hz")
    if poles and all(p.shape is None for p in poles):
        notes.append(f"MAC: the {name} twin's model shapes at its sensors are not given here")
    table = Table("Identified modes against the model's", COLUMNS, mode_table(ident, poles, ch))
    return Section(KEY, TITLE, (figure,), (table,), tuple(notes))
