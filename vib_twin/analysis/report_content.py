"""From a bag to a ``RunContent``: recorded config, ``system.analyze``, modes, figure data.

The headline numbers are taken from ``system.analyze(bag)`` unchanged (the report shows
what ``vib-twin analyze`` computes); the only derived number is the cab seat's VDV
extrapolated to the 8 h day, with the same assumption A(8) makes (the record represents the
whole exposure). Time histories and spectra are read from the bag again for the plots.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.fatigue import rainflow, range_histogram
from vib_twin.analysis.iso2631 import (
    ACTION_VALUE_MS2,
    GRAVITY_MS2,
    LIMIT_VALUE_MS2,
    REFERENCE_DURATION_H,
    Weighting,
    apply_weighting,
    running_rms,
)
from vib_twin.analysis.report_model import (
    FigureSpec,
    FloatArray,
    Headline,
    Line,
    Marker,
    MarkerKind,
    ModeRow,
    Panel,
    PanelKind,
    RunContent,
    Table,
    format_number,
)
from vib_twin.analysis.settling import VC_CRITERIA, third_octave_velocity
from vib_twin.analysis.spectra import welch_psd
from vib_twin.bag import reader
from vib_twin.errors import VibTwinError
from vib_twin.models.modes import Mode
from vib_twin.systems import get_system
from vib_twin.systems.base import ReferenceMode, TwinSystem, pair_with_reference

# Directive 2002/44/EC, Art. 3(b): whole-body daily exposure as vibration dose value.
VDV_ACTION = 9.1  # m/s^1.75
VDV_LIMIT = 21.0  # m/s^1.75
SEED_002_YAW_AMPLITUDE_DEG = 10.0  # phi_d = (pi/18) sin(pi t)
SEED_002_BALL_X_M = 0.24e-3  # Fig. 7: ball X equilibrium
SEED_002_BALL_X_HZ = 975.0
PSD_F_MIN_HZ = 0.25  # lowest frequency drawn on the log axes (the Welch resolution)
NEGLIGIBLE_RMS = 1e-9  # a channel below this (units of the signal) is left out of the PSD
CAB_PSD_MAX_HZ = 100.0  # the paper's band is 0-50 Hz; ISO 2631-1 weights up to 100 Hz


def run_slug(bag: Path) -> str:
    """File-name stem of a run's page: the bag's name, safe characters only."""
    name = bag.stem if bag.is_file() else Path(str(bag).rstrip("/")).name
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "run"
    return slug


def load_config(bag: Path) -> dict[str, Any]:
    """The recorded /vib_twin/config, or AnalysisError naming the bag."""
    config = reader.read_config(bag)
    if config is None:
        raise AnalysisError(
            f"bag {bag} has no {reader.CONFIG_TOPIC} topic (or it is not a YAML mapping); "
            "cannot tell which twin made it or with which parameters"
        )
    for key in ("system", "parameters"):
        if key not in config:
            raise AnalysisError(f"bag {bag}: {reader.CONFIG_TOPIC} has no '{key}' entry")
    if not isinstance(config["parameters"], dict):
        raise AnalysisError(f"bag {bag}: {reader.CONFIG_TOPIC} 'parameters' is not a mapping")
    return config


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else value


def mode_rows(modes: list[Mode], reference: list[ReferenceMode]) -> tuple[ModeRow, ...]:
    """Every model mode; a paper mode is paired as ``vib-twin modes`` pairs it (the first
    oscillatory mode dominated by the same DOF); unmatched paper modes get a row of their own."""
    pairs = pair_with_reference(modes, reference)
    paired = {i: ref for ref, i in zip(reference, pairs, strict=True) if i is not None}
    rows = [
        ModeRow(
            number=i + 1,
            dominant=m.dominant,
            model_hz=_or_nan(m.frequency_hz),
            damped_hz=_or_nan(m.damped_frequency_hz),
            damping_ratio=_or_nan(m.damping_ratio),
            paper_label=paired[i].label if i in paired else "",
            paper_hz=paired[i].frequency_hz if i in paired else None,
            source=paired[i].source if i in paired else "",
            kind=m.kind.value,
            time_constant_s=_or_nan(m.time_constant_s),
        )
        for i, m in enumerate(modes)
    ]
    rows += [
        ModeRow(None, r.dominant, math.nan, math.nan, math.nan, r.label, r.frequency_hz, r.source)
        for r, i in zip(reference, pairs, strict=True)
        if i is None
    ]
    return tuple(rows)


def mode_markers(rows: tuple[ModeRow, ...]) -> tuple[Marker, ...]:
    """Paper frequencies (solid) and model frequencies (dotted) for spectra."""
    markers = [
        Marker(r.paper_hz, f"paper {r.paper_label} {r.paper_hz:g} Hz", MarkerKind.PAPER)
        for r in rows
        if r.paper_hz is not None
    ]
    markers += [
        Marker(r.model_hz, f"model {r.dominant} {r.model_hz:.3g} Hz", MarkerKind.MODEL)
        for r in rows
        if math.isfinite(r.model_hz) and r.model_hz > 0
    ]
    return tuple(markers)


def _psd_line(signal: FloatArray, fs: float, label: str, f_max: float = math.inf) -> Line:
    psd = welch_psd(signal, fs)
    keep = (psd.frequency_hz >= PSD_F_MIN_HZ) & (psd.frequency_hz <= f_max)
    return Line(np.asarray(psd.frequency_hz[keep]), np.asarray(psd.psd[keep]), label)


def _time(stamp_ns: Any) -> FloatArray:
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    return np.asarray((stamps - stamps[0]) * 1e-9, dtype=np.float64)


def _since(stamp_ns: Any, t0_ns: int) -> FloatArray:
    return np.asarray((np.asarray(stamp_ns, dtype=np.int64) - t0_ns) * 1e-9, dtype=np.float64)


def _rate(t: FloatArray) -> float:
    return 1.0 / float(np.median(np.diff(t)))


def _get(doc: dict[str, Any], *keys: str) -> Any:
    """doc[k1][k2]...; None if any level is missing."""
    node: Any = doc
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


# --------------------------------------------------------------------------- cab_seat


def _cab_seat(bag: Path, result: dict[str, Any], rows: tuple[ModeRow, ...]) -> dict[str, Any]:
    seat_imu, cab_imu = "/seat/imu", "/cab/imu"
    topics = result["topics"]
    headlines: list[Headline] = []
    notes: list[str] = []
    for topic, what in ((seat_imu, "seat"), (cab_imu, "cab")):
        power = _get(topics, topic, "linear_acceleration", "z", "total_power_0_50hz")
        if power is not None:
            headlines.append(
                Headline(
                    f"{what}_total_power_0_50hz",
                    f"{what} vertical acceleration, total power 0–50 Hz",
                    float(power),
                    "(m/s²)²",
                    reference="paper Figs. 5–8 (objective: seat + cab)",
                )
            )
    iso = result.get("seat_vertical_iso2631")
    duration = float(_get(topics, seat_imu, "duration_s") or 0.0)
    if iso:
        vdv_8h = float(iso["vdv"]) * (REFERENCE_DURATION_H * 3600.0 / duration) ** 0.25
        headlines += [
            Headline("a_w", "seat a_w (ISO 2631-1, Wk)", float(iso["a_w"]), "m/s²"),
            Headline("mtvv", "seat MTVV (1 s running r.m.s.)", float(iso["mtvv"]), "m/s²"),
            Headline("vdv", "seat VDV of the record", float(iso["vdv"]), "m/s^1.75"),
            Headline(
                "vdv_8h",
                "seat VDV extrapolated to 8 h (record × (8 h / T)^¼)",
                vdv_8h,
                "m/s^1.75",
                reference=f"2002/44/EC action {VDV_ACTION:g} / limit {VDV_LIMIT:g} m/s^1.75",
            ),
            Headline("crest_factor", "seat crest factor", float(iso["crest_factor"]), "1"),
            Headline(
                "a8",
                "seat A(8) (the record taken as the 8 h day)",
                float(iso["a8"]),
                "m/s²",
                reference=f"2002/44/EC action {ACTION_VALUE_MS2:g} / limit "
                f"{LIMIT_VALUE_MS2:g} m/s²",
            ),
            Headline("verdict", "A(8) verdict, EU 2002/44/EC", str(iso["verdict"])),
        ]
    else:
        notes.append(f"no {seat_imu} in the bag: no ISO 2631-1 metrics")
    headlines.append(Headline("record_s", "record length", duration, "s"))

    figures: list[FigureSpec] = []
    info = reader.topics(bag)
    series = {t: reader.read_imu(bag, t) for t in (seat_imu, cab_imu) if t in info}
    acc_lines = tuple(
        Line(_time(s.stamp_ns), s.linear_acceleration[:, 2] - GRAVITY_MS2, f"{t} z")
        for t, s in series.items()
    )
    time_panels = [
        Panel(
            "vertical acceleration (specific force − g)",
            "time (s)",
            "acceleration (m/s²)",
            acc_lines,
        )
    ]
    if seat_imu in series and iso:
        s = series[seat_imu]
        t = _time(s.stamp_ns)
        fs = _rate(t)
        z = s.linear_acceleration[:, 2]
        aw = apply_weighting(z - z.mean(), fs, Weighting.WK, start_at_rest=True)
        run = running_rms(aw, fs)
        time_panels.append(
            Panel(
                "seat vertical acceleration, ISO 2631-1 Wk-weighted",
                "time (s)",
                "weighted acceleration (m/s²)",
                (Line(t, aw, "a_w(t)"), Line(t[t.size - run.size :], run, "running r.m.s. 1 s")),
                (
                    Marker(
                        float(iso["a_w"]),
                        f"a_w {float(iso['a_w']):.3g} m/s²",
                        MarkerKind.MODEL,
                        "y",
                    ),
                ),
            )
        )
    figures.append(
        FigureSpec(
            "time",
            "Time histories",
            "Seat and cab IMUs (REP-145, gravity removed).",
            tuple(time_panels),
        )
    )
    markers = mode_markers(rows)
    psd_panels = [
        Panel(
            "vertical acceleration PSD (Welch, Hann, 50 % overlap)",
            "frequency (Hz)",
            "PSD ((m/s²)²/Hz)",
            tuple(
                _psd_line(
                    s.linear_acceleration[:, 2], _rate(_time(s.stamp_ns)), f"{t} z", CAB_PSD_MAX_HZ
                )
                for t, s in series.items()
            ),
            markers,
            logx=True,
            logy=True,
        )
    ]
    if cab_imu in series:
        s = series[cab_imu]
        t = _time(s.stamp_ns)
        fs = _rate(t)
        angular = np.gradient(s.angular_velocity, 1.0 / fs, axis=0)
        lines = tuple(
            _psd_line(angular[:, i], fs, f"cab {name} acceleration", CAB_PSD_MAX_HZ)
            for i, name in enumerate(("roll", "pitch"))
            if float(np.sqrt(np.mean(angular[:, i] ** 2))) > NEGLIGIBLE_RMS
        )
        if lines:
            psd_panels.append(
                Panel(
                    "cab angular acceleration PSD",
                    "frequency (Hz)",
                    "PSD ((rad/s²)²/Hz)",
                    lines,
                    markers,
                    logx=True,
                    logy=True,
                )
            )
        else:
            notes.append("cab roll and pitch accelerations are zero (symmetric excitation)")
    figures.append(
        FigureSpec(
            "psd",
            "Power spectral densities",
            "Solid red lines: seed 000 Table 2 (measured); dotted grey: this model's modes.",
            tuple(psd_panels),
        )
    )
    if iso:
        figures.append(
            FigureSpec(
                "exposure",
                "Whole-body exposure against Directive 2002/44/EC",
                "The record is taken as representative of the 8 h working day.",
                (
                    Panel(
                        "daily exposure A(8)",
                        "",
                        "A(8) (m/s²)",
                        (Line(np.zeros(1), np.array([float(iso["a8"])]), "seat A(8)"),),
                        (
                            Marker(
                                ACTION_VALUE_MS2,
                                f"action {ACTION_VALUE_MS2:g}",
                                MarkerKind.LIMIT,
                                "y",
                            ),
                            Marker(
                                LIMIT_VALUE_MS2, f"limit {LIMIT_VALUE_MS2:g}", MarkerKind.LIMIT, "y"
                            ),
                        ),
                        kind=PanelKind.BAR,
                    ),
                    Panel(
                        "vibration dose value, 8 h",
                        "",
                        "VDV (m/s^1.75)",
                        (Line(np.zeros(1), np.array([vdv_8h]), "seat VDV 8 h"),),
                        (
                            Marker(VDV_ACTION, f"action {VDV_ACTION:g}", MarkerKind.LIMIT, "y"),
                            Marker(VDV_LIMIT, f"limit {VDV_LIMIT:g}", MarkerKind.LIMIT, "y"),
                        ),
                        kind=PanelKind.BAR,
                    ),
                ),
            )
        )
    rows_t = tuple(
        (
            topic,
            f"{entry['sample_rate_hz']:.1f}",
            format_number(entry["linear_acceleration"]["z"]["rms"]),
            format_number(entry["linear_acceleration"]["z"]["total_power_0_50hz"]),
            ", ".join(f"{f:.2f}" for f in entry["linear_acceleration"]["z"]["peak_frequencies_hz"]),
        )
        for topic, entry in topics.items()
    )
    tables = (
        Table(
            "IMU channels (vertical)",
            (
                "topic",
                "rate (Hz)",
                "r.m.s. (m/s²)",
                "total power 0–50 Hz ((m/s²)²)",
                "spectral peaks (Hz)",
            ),
            rows_t,
        ),
    )
    return {"headlines": headlines, "figures": figures, "tables": tables, "notes": notes}


# --------------------------------------------------------------------------- isolation_table


def _isolation_table(
    bag: Path, result: dict[str, Any], rows: tuple[ModeRow, ...]
) -> dict[str, Any]:
    from vib_twin.analysis.isolation_table import BAND_WIDTH_CYCLES, STAGE_JOINTS, TABLE_JOINTS

    move_end = float(result["move_end_s"])
    settling = result["settling_time_s"]
    headlines = [
        Headline(
            "peak_horizontal_m",
            "table peak horizontal excursion during the move",
            float(result["peak_horizontal_m"]),
            "m",
            1e6,
            "µm",
            "paper: horizontal > vertical",
        ),
        Headline(
            "peak_vertical_m",
            "table peak vertical excursion during the move",
            float(result["peak_vertical_m"]),
            "m",
            1e6,
            "µm",
        ),
        Headline(
            "settling_time_s",
            "settling time after the move (±1 µm / ±1 µrad)",
            None if settling is None else float(settling),
            "s",
        ),
        Headline(
            "vc_class_during_move", "VC class during the move", str(result["vc_class_during_move"])
        ),
        Headline(
            "vc_class_after_settling",
            "VC class after settling",
            str(result["vc_class_after_settling"]),
        ),
        Headline("move_end_s", "the stage stops at", move_end, "s"),
    ]
    for joint, s in result.get("stage", {}).items():
        headlines.append(
            Headline(
                f"{joint}_peak_acceleration",
                f"{joint} peak acceleration",
                float(s["peak_acceleration"]),
                "m/s²",
            )
        )
    table = reader.read_joint_states(bag, TABLE_JOINTS)
    t = _time(table.stamp_ns)
    fs = _rate(t)
    events = [Marker(move_end, "move ends", MarkerKind.EVENT)]
    if settling is not None:
        events.append(Marker(move_end + float(settling), "settled", MarkerKind.EVENT))
    names = table.names
    panels = [
        Panel(
            "table translation (from the static equilibrium)",
            "time (s)",
            "displacement (µm)",
            tuple(Line(t, table.position[:, i] * 1e6, names[i]) for i in range(3)),
            tuple(events),
        ),
        Panel(
            "table rotation",
            "time (s)",
            "angle (µrad)",
            tuple(Line(t, table.position[:, i] * 1e6, names[i]) for i in range(3, 6)),
            tuple(events),
        ),
    ]
    if reader.topics(bag).get(STAGE_JOINTS):
        stage = reader.read_joint_states(bag, STAGE_JOINTS)
        ts = _time(stage.stamp_ns)
        panels.append(
            Panel(
                "stage setpoint",
                "time (s)",
                "position (m)",
                tuple(Line(ts, stage.position[:, j], n) for j, n in enumerate(stage.names)),
                tuple(events),
            )
        )
    figures = [
        FigureSpec(
            "time",
            "Time histories",
            "Table DOFs at its centre of gravity; dash-dot: "
            "the move ends and the table is settled.",
            tuple(panels),
        ),
        FigureSpec(
            "psd",
            "Power spectral densities",
            "Table velocity; dotted grey: this model's modes (stage stopped). Seed 001 states "
            "no natural frequencies.",
            (
                Panel(
                    "table translational velocity PSD",
                    "frequency (Hz)",
                    "PSD ((m/s)²/Hz)",
                    tuple(_psd_line(table.velocity[:, i], fs, names[i]) for i in range(3)),
                    mode_markers(rows),
                    logx=True,
                    logy=True,
                ),
            ),
        ),
    ]
    vc_lines = []
    for label, mask in (
        ("during the move", t <= move_end),
        ("after settling", t > move_end + float(settling)) if settling is not None else ("", None),
    ):
        if mask is None or mask.sum() < 16:
            continue
        duration = mask.sum() / fs
        f_low = max(1.0, BAND_WIDTH_CYCLES / duration)
        if f_low > 80.0 or fs < 180.0:
            continue
        spectra = [
            third_octave_velocity(table.velocity[mask, i], fs, f_low=f_low) for i in range(3)
        ]
        worst = np.nanmax(np.vstack([s.rms for s in spectra]), axis=0)
        vc_lines.append(Line(np.asarray(spectra[0].centre_hz), worst, f"worst axis, {label}"))
    if vc_lines:
        figures.append(
            FigureSpec(
                "vc",
                "Vibration criteria",
                "One-third-octave r.m.s. velocity, worst of x, y, z, against the VC curves.",
                (
                    Panel(
                        "one-third-octave velocity",
                        "band centre frequency (Hz)",
                        "r.m.s. velocity (m/s)",
                        tuple(vc_lines),
                        tuple(Marker(v, k, MarkerKind.LIMIT, "y") for k, v in VC_CRITERIA.items()),
                        logx=True,
                        logy=True,
                    ),
                ),
            )
        )
    dof_rows = []
    for name, d in result["dofs"].items():
        unit = "µm" if d["unit"] == "m" else "µrad"
        settle = d["settling_time_s"]
        dof_rows.append(
            (
                name,
                f"{format_number(d['peak_during_move'] * 1e6)} {unit}",
                "not reached" if settle is None else f"{format_number(settle)} s",
                f"{format_number(d['residual_amplitude'] * 1e6)} {unit}",
                f"{format_number(d['final_value'] * 1e6)} {unit}",
            )
        )
    tables = (
        Table(
            "Per DOF",
            ("DOF", "peak during the move", "settling time", "residual amplitude", "final value"),
            tuple(dof_rows),
        ),
    )
    return {"headlines": headlines, "figures": figures, "tables": tables, "notes": []}


# --------------------------------------------------------------------------- reflexion_joint


def _rainflow_panel(
    signal: FloatArray, del_value: float, title: str, unit: str, scale: float
) -> Panel:
    edges, counts = range_histogram(rainflow(signal), bins=20)
    return Panel(
        title,
        f"cycle range ({unit})",
        "cycles",
        (Line(edges * scale, counts, title),),
        (Marker(del_value * scale, f"DEL {del_value * scale:.3g} {unit}", MarkerKind.MODEL),),
        kind=PanelKind.HIST,
    )


def _yaw_test(bag: Path, y: dict[str, Any], rows: tuple[ModeRow, ...]) -> dict[str, Any]:
    from vib_twin.analysis.reflexion_joint import (
        CONSTRAINTS,
        JOINTS,
        REFERENCE,
        actuator_forces,
    )

    tr = y["tracking"]
    forces = y["actuator_force_n"]
    constraints = y["constraint_forces"]
    durability = y["durability"]
    amplitude_deg = math.degrees(float(y["yaw_amplitude_rad"]))
    headlines = [
        Headline(
            "yaw_amplitude_rad",
            "yaw reference amplitude",
            float(y["yaw_amplitude_rad"]),
            "rad",
            180.0 / math.pi,
            "°",
            f"seed 002: {SEED_002_YAW_AMPLITUDE_DEG:g}°",
        ),
        Headline(
            "tracking_rms_rad",
            "yaw tracking error r.m.s. (after the first period)",
            float(tr["rms_rad"]),
            "rad",
        ),
        Headline(
            "tracking_rms_percent",
            "yaw tracking error r.m.s., % of the amplitude",
            float(tr["rms_percent_of_amplitude"]),
            "%",
        ),
        Headline(
            "tracking_max_rad",
            "yaw tracking error max (after the first period)",
            float(tr["max_rad"]),
            "rad",
        ),
    ]
    for name in ("F_X", "F_Z"):
        headlines.append(
            Headline(
                f"actuator_{name}_peak_n", f"actuator {name} peak", float(forces[name]["peak"]), "N"
            )
        )
        headlines.append(
            Headline(
                f"actuator_{name}_peak_after_first_period_n",
                f"actuator {name} peak after the first period",
                float(forces[name]["peak_after_first_period"]),
                "N",
            )
        )
    for name, c in constraints.items():
        headlines.append(
            Headline(
                f"constraint_{name}_peak",
                f"rig constraint {name} peak",
                float(c["peak"]),
                str(c["unit"]).replace("*", "·"),
            )
        )
    m = float(durability["basquin_exponent"])
    for key, label, unit in (
        ("actuator_F_Z_n", "actuator F_Z", "N"),
        ("actuator_F_X_n", "actuator F_X", "N"),
        ("seal_motion_ball_x_m", "seal motion (ball X)", "m"),
    ):
        headlines.append(
            Headline(
                f"del_{key}",
                f"damage-equivalent range, {label} (m = {m:g})",
                float(durability[key]["damage_equivalent_range"]),
                unit,
            )
        )
    if "ball_z" in constraints:
        headlines.append(
            Headline(
                "del_constraint_ball_z",
                f"damage-equivalent range, rig constraint ball_z (m = {m:g})",
                float(constraints["ball_z"]["damage_equivalent_range"]),
                "N",
            )
        )

    joints = reader.read_joint_states(bag, JOINTS)
    ref = reader.read_joint_states(bag, REFERENCE)
    w_ns, force = actuator_forces(bag)
    tw = _time(w_ns)
    cons = reader.read_joint_states(bag, CONSTRAINTS)
    t0 = int(joints.stamp_ns[0])
    tj = _since(joints.stamp_ns, t0)
    tr_ = _since(ref.stamp_ns, t0)
    tc = _since(cons.stamp_ns, t0)
    yaw_i = joints.names.index("yaw")
    common, ji, ri = np.intersect1d(joints.stamp_ns, ref.stamp_ns, return_indices=True)
    error = joints.position[ji, yaw_i] - ref.position[ri, 0]
    period = float(y["test_period_s"])
    first = (Marker(period, "end of the first period", MarkerKind.EVENT),)
    amp = (
        Marker(SEED_002_YAW_AMPLITUDE_DEG, "seed 002: +10°", MarkerKind.PAPER, "y"),
        Marker(-SEED_002_YAW_AMPLITUDE_DEG, "seed 002: −10°", MarkerKind.PAPER, "y"),
    )
    effort = cons.effort
    c_lines = tuple(
        Line(tc, effort[:, i] * 1e-3, n) for i, n in enumerate(cons.names) if n.startswith("ball")
    )
    panels = (
        Panel(
            "yaw (seed 002 §5 test)",
            "time (s)",
            "yaw (°)",
            (
                Line(tj, np.degrees(joints.position[:, yaw_i]), "yaw"),
                Line(tr_, np.degrees(ref.position[:, 0]), "reference φ_d"),
            ),
            amp + first,
        ),
        Panel(
            "yaw tracking error",
            "time (s)",
            "error (µrad)",
            (Line(_since(common, t0), error * 1e6, "yaw − φ_d"),),
            first,
        ),
        Panel(
            "actuator forces at E (Fig. 12)",
            "time (s)",
            "force (kN)",
            (Line(tw, force[:, 0] * 1e-3, "F_X"), Line(tw, force[:, 1] * 1e-3, "F_Z")),
            first,
        ),
        Panel("rig constraint forces (Fig. 13)", "time (s)", "force (kN)", c_lines, first),
    )
    fs_w = _rate(tw)
    fs_j = _rate(tj)
    markers = mode_markers(rows)
    ball_x = joints.position[:, joints.names.index("ball_x")]
    figures = [
        FigureSpec(
            "time",
            "Time histories",
            f"Yaw against the reference ({amplitude_deg:.3g}° amplitude; seed 002 "
            "targets 10°), actuator and constraint forces.",
            panels,
        ),
        FigureSpec(
            "psd",
            "Power spectral densities",
            "Solid red: seed 002's frequencies (Fig. 7); dotted grey: this model's modes.",
            (
                Panel(
                    "actuator force PSD",
                    "frequency (Hz)",
                    "PSD (N²/Hz)",
                    (_psd_line(force[:, 0], fs_w, "F_X"), _psd_line(force[:, 1], fs_w, "F_Z")),
                    markers,
                    logx=True,
                    logy=True,
                ),
                Panel(
                    "ball X (seal) displacement PSD",
                    "frequency (Hz)",
                    "PSD (m²/Hz)",
                    (_psd_line(ball_x, fs_j, "ball_x"),),
                    markers,
                    logx=True,
                    logy=True,
                ),
            ),
        ),
    ]
    hist = [
        _rainflow_panel(
            force[:, 1],
            float(durability["actuator_F_Z_n"]["damage_equivalent_range"]),
            "actuator F_Z",
            "kN",
            1e-3,
        ),
        _rainflow_panel(
            force[:, 0],
            float(durability["actuator_F_X_n"]["damage_equivalent_range"]),
            "actuator F_X",
            "kN",
            1e-3,
        ),
    ]
    if "ball_z" in cons.names:
        hist.append(
            _rainflow_panel(
                effort[:, cons.names.index("ball_z")],
                float(constraints["ball_z"]["damage_equivalent_range"]),
                "rig constraint ball_z",
                "kN",
                1e-3,
            )
        )
    figures.append(
        FigureSpec(
            "rainflow",
            "Rainflow histograms (ASTM E1049-85)",
            f"Cycle ranges in 20 bins; dotted: the damage-equivalent range over "
            f"{float(durability['equivalent_cycles']):.3g} equivalent cycles (Basquin m = {m:g}).",
            tuple(hist),
        )
    )
    load_rows = tuple(
        (
            name,
            str(c["unit"]).replace("*", "·"),
            format_number(c["peak"]),
            format_number(c["mean"]),
            format_number(c["cycles"]),
            format_number(c["max_range"]),
            format_number(c["damage_equivalent_range"]),
        )
        for name, c in list(constraints.items())
        + [
            (k, v | {"unit": "m" if k.endswith("_m") else "N"})
            for k, v in durability.items()
            if isinstance(v, dict)
        ]
    )
    tables = (
        Table(
            "Loads and durability",
            ("signal", "unit", "peak", "mean", "cycles", "max range", "DEL range"),
            load_rows,
        ),
    )
    return {"headlines": headlines, "figures": figures, "tables": tables, "notes": []}


def _free_joint(bag: Path, f: dict[str, Any], rows: tuple[ModeRow, ...]) -> dict[str, Any]:
    from vib_twin.analysis.reflexion_joint import JOINTS

    headlines = [
        Headline(
            "ball_x_final_mean_m",
            "ball X equilibrium (second half of the record)",
            float(f["ball_x_final_mean_m"]),
            "m",
            1e3,
            "mm",
            f"seed 002 Fig. 7: {SEED_002_BALL_X_M * 1e3:g} mm",
        ),
    ]
    if "ball_x_ringing_hz" in f:
        headlines.append(
            Headline(
                "ball_x_ringing_hz",
                "ball X ringing frequency",
                float(f["ball_x_ringing_hz"]),
                "Hz",
                reference=f"seed 002: ~{SEED_002_BALL_X_HZ:g} Hz",
            )
        )
    joints = reader.read_joint_states(bag, JOINTS)
    t = _time(joints.stamp_ns)
    idx = {n: i for i, n in enumerate(joints.names)}
    panels = (
        Panel(
            "ball translation",
            "time (s)",
            "displacement (mm)",
            tuple(
                Line(t, joints.position[:, idx[n]] * 1e3, n) for n in ("ball_x", "ball_y", "ball_z")
            ),
            (Marker(SEED_002_BALL_X_M * 1e3, "seed 002: X̄ 0.24 mm", MarkerKind.PAPER, "y"),),
        ),
        Panel(
            "joint rotation",
            "time (s)",
            "angle (°)",
            tuple(
                Line(t, np.degrees(joints.position[:, idx[n]]), n) for n in ("yaw", "pitch", "roll")
            ),
        ),
        Panel(
            "slider",
            "time (s)",
            "slider x_G (m)",
            (Line(t, joints.position[:, idx["slider_x"]], "slider_x"),),
        ),
    )
    fs = _rate(t)
    figures = [
        FigureSpec("time", "Time histories", "Joint coordinates (seed 002 housing frame).", panels),
        FigureSpec(
            "psd",
            "Power spectral densities",
            "Solid red: seed 002's frequencies; dotted grey: this model's modes.",
            (
                Panel(
                    "ball X displacement PSD",
                    "frequency (Hz)",
                    "PSD (m²/Hz)",
                    (_psd_line(joints.position[:, idx["ball_x"]], fs, "ball_x"),),
                    mode_markers(rows),
                    logx=True,
                    logy=True,
                ),
            ),
        ),
    ]
    return {"headlines": headlines, "figures": figures, "tables": (), "notes": []}


def _reflexion_joint(
    bag: Path, result: dict[str, Any], rows: tuple[ModeRow, ...]
) -> dict[str, Any]:
    if "yaw_test" in result:
        return _yaw_test(bag, result["yaw_test"], rows)
    return _free_joint(bag, result["free"], rows)


_BUILDERS = {
    "cab_seat": _cab_seat,
    "isolation_table": _isolation_table,
    "reflexion_joint": _reflexion_joint,
}


def recorded_values(system: TwinSystem, bag: Path, parameters: dict[str, Any]) -> dict[str, Any]:
    """The run's parameters: the schema's defaults updated with the recorded ones."""
    try:
        return system.schema.validate(parameters, f"bag {bag}: {reader.CONFIG_TOPIC}")
    except VibTwinError as exc:
        raise AnalysisError(f"bag {bag}: the recorded parameters are not valid: {exc}") from None


def load_run(bag: Path, slug: str | None = None) -> RunContent:
    """Read, analyse and prepare one bag for its page."""
    bag = Path(bag)
    config = load_config(bag)
    system = get_system(str(config["system"]))
    values = recorded_values(system, bag, config["parameters"])
    try:
        modes = system.modes(values)
    except VibTwinError as exc:
        raise AnalysisError(f"bag {bag}: modes of the recorded parameters: {exc}") from None
    rows = mode_rows(modes, system.reference_modes())
    result = system.analyze(bag)
    parts = _BUILDERS[system.name.value](bag, result, rows)
    extra = {
        k: v
        for k, v in config.items()
        if k not in ("system", "scenario", "parameters", "vib_twin_version")
    }
    return RunContent(
        bag=bag,
        slug=slug or run_slug(bag),
        system=system.name.value,
        scenario=str(config.get("scenario", "unknown")),
        version=str(config.get("vib_twin_version", "unknown")),
        parameters=dict(config["parameters"]),
        config_extra=extra,
        headlines=tuple(parts["headlines"]),
        modes=rows,
        figures=tuple(parts["figures"]),
        tables=tuple(parts["tables"]),
        notes=tuple(parts["notes"]),
        analysis=result,
    )
