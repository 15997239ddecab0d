"""Tests of vib_twin.excitation.measured: CSV base motion, integration, resampling."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vib_twin.excitation.errors import ExcitationError, ExcitationFileError
from vib_twin.excitation.measured import (
    FloatArray,
    MeasuredBaseMotion,
    integrate_acceleration,
    load_base_motion_csv,
    resample,
)

F_HZ = 2.0
AMPLITUDE = 0.01  # m
OMEGA = 2 * math.pi * F_HZ


def _write(
    path: Path, header: str, time: FloatArray, columns: FloatArray, comments: tuple[str, ...] = ()
) -> Path:
    lines = [*comments, header]
    lines += [
        f"{float(t)!r}," + ",".join(repr(float(v)) for v in row)
        for t, row in zip(time, columns, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _sine_acceleration(t: FloatArray, phase: float = 0.3) -> FloatArray:
    return -(OMEGA**2) * AMPLITUDE * np.sin(OMEGA * t + phase)


def _rel_rms(x: FloatArray, ref: FloatArray) -> float:
    return float(np.sqrt(np.mean((x - ref) ** 2)) / np.sqrt(np.mean(ref**2)))


# ------------------------------------------------------------------------- physics


def test_displacement_file_velocity_by_gradient(tmp_path: Path) -> None:
    t = np.arange(2001, dtype=np.float64) * 0.001
    q = np.column_stack([AMPLITUDE * np.sin(OMEGA * t + k) for k in range(4)])
    path = _write(
        tmp_path / "disp.csv",
        " t , q1,q2 ,q3,  q4 ",
        t,
        q,
        comments=("# mount displacements", "#  second comment"),
    )
    motion = load_base_motion_csv(path)
    assert motion.source == "displacement"
    assert motion.time.shape == (2001,) and motion.displacement.shape == (2001, 4)
    assert motion.dt == pytest.approx(0.001)
    np.testing.assert_allclose(motion.displacement, q)
    v_true = np.column_stack([AMPLITUDE * OMEGA * np.cos(OMEGA * t + k) for k in range(4)])
    # 2nd-order differences: error ~ (w dt)^2 / 6 relative, 3e-5 here, edges included.
    np.testing.assert_allclose(motion.velocity, v_true, atol=1e-4 * AMPLITUDE * OMEGA)
    assert not motion.velocity.flags.writeable


@pytest.mark.parametrize("phase", [0.0, 0.3, math.pi / 2])
def test_acceleration_file_recovers_sine_displacement(tmp_path: Path, phase: float) -> None:
    fs, duration = 500.0, 20.0
    t = np.arange(int(duration * fs) + 1) / fs
    a = np.column_stack([_sine_acceleration(t, phase + k) for k in range(4)])
    motion = load_base_motion_csv(_write(tmp_path / "acc.csv", "t,a1,a2,a3,a4", t, a))
    assert motion.source == "acceleration"
    inner = (t > 1.0) & (t < t[-1] - 1.0)
    errors = []
    for k in range(4):
        x_true = AMPLITUDE * np.sin(OMEGA * t + phase + k)
        v_true = AMPLITUDE * OMEGA * np.cos(OMEGA * t + phase + k)
        errors.append(
            (
                _rel_rms(motion.displacement[inner, k], x_true[inner]),
                _rel_rms(motion.velocity[inner, k], v_true[inner]),
            )
        )
    worst_x, worst_v = np.max(errors, axis=0)
    print(
        f"phase {phase:.2f}: worst r.m.s. error displacement {worst_x:.4f}, velocity {worst_v:.4f}"
    )
    assert worst_x < 0.02
    assert worst_v < 0.02


def test_acceleration_bias_does_not_drift() -> None:
    fs, duration = 500.0, 30.0
    t = np.arange(int(duration * fs) + 1) / fs
    clean = _sine_acceleration(t)
    x_clean, _ = integrate_acceleration(clean, 1 / fs)
    x_bias, v_bias = integrate_acceleration(clean + 0.5, 1 / fs)  # 0.5 m/s^2 sensor bias
    # Without drift removal 0.5 m/s^2 would give 0.5 t^2 / 2 = 225 m after 30 s.
    x_true = AMPLITUDE * np.sin(OMEGA * t + 0.3)
    inner = (t > 1.0) & (t < t[-1] - 1.0)
    print(
        f"bias: r.m.s. error {_rel_rms(x_bias[inner], x_true[inner]):.4f}, "
        f"max |x| {np.max(np.abs(x_bias)):.5f} m"
    )
    assert _rel_rms(x_bias[inner], x_true[inner]) < 0.02
    np.testing.assert_allclose(x_bias, x_clean, atol=1e-9)  # the bias is removed exactly
    assert np.max(np.abs(x_bias)) < 1.2 * AMPLITUDE
    last = t > t[-1] - 3.0
    assert abs(np.mean(x_bias[last])) < 0.02 * AMPLITUDE
    assert abs(np.mean(v_bias[last])) < 0.02 * AMPLITUDE * OMEGA


def test_linearly_drifting_bias_is_removed() -> None:
    fs = 200.0
    t = np.arange(int(20 * fs) + 1) / fs
    x, _ = integrate_acceleration(_sine_acceleration(t) + 0.2 + 0.01 * t, 1 / fs)
    x_true = AMPLITUDE * np.sin(OMEGA * t + 0.3)
    inner = (t > 1.0) & (t < t[-1] - 1.0)
    assert _rel_rms(x[inner], x_true[inner]) < 0.02


def test_integrated_velocity_is_derivative_of_displacement() -> None:
    fs = 1000.0
    t = np.arange(int(15 * fs) + 1) / fs
    a = np.column_stack([_sine_acceleration(t), _sine_acceleration(t, 1.0) * 0.5])
    x, v = integrate_acceleration(a, 1 / fs)
    assert x.shape == v.shape == (t.size, 2)
    dxdt = np.gradient(x, 1 / fs, axis=0, edge_order=2)
    assert _rel_rms(dxdt[:, 0], v[:, 0]) < 0.005


def test_highpass_passes_body_modes() -> None:
    fs = 200.0
    t = np.arange(int(60 * fs) + 1) / fs
    x, _ = integrate_acceleration(_sine_acceleration(t), 1 / fs, highpass_hz=0.2)
    inner = (t > 10) & (t < 50)
    gain = np.sqrt(np.mean(x[inner] ** 2)) / (AMPLITUDE / math.sqrt(2))
    assert gain == pytest.approx(1.0, abs=2e-3)


def test_integrate_acceleration_validation() -> None:
    with pytest.raises(ExcitationError, match=r"highpass_hz = -1.0 is invalid"):
        integrate_acceleration(np.zeros(100), 0.01, highpass_hz=-1.0)
    with pytest.raises(ExcitationError, match=r"highpass_hz = 60.0 is invalid.*Nyquist.*50 Hz"):
        integrate_acceleration(np.zeros(100), 0.01, highpass_hz=60.0)
    with pytest.raises(ExcitationError, match=r"dt = 0.0 is invalid"):
        integrate_acceleration(np.zeros(100), 0.0)
    with pytest.raises(ExcitationError, match=r"shape \(3,\)"):
        integrate_acceleration(np.zeros(3), 0.01)


# ------------------------------------------------------------------------ resample


def test_resample_linear_interpolation(tmp_path: Path) -> None:
    t = np.arange(101, dtype=np.float64) * 0.01
    q = np.column_stack([t, 2 * t, t**2, np.full_like(t, 0.5)])
    motion = load_base_motion_csv(_write(tmp_path / "q.csv", "t,q1,q2,q3,q4", t, q))
    fine = resample(motion, 0.0025)
    assert fine.time.size == 401 and fine.dt == pytest.approx(0.0025)
    assert fine.source == "displacement"
    np.testing.assert_allclose(fine.displacement[:, 0], fine.time, atol=1e-12)
    np.testing.assert_allclose(fine.displacement[:, 3], 0.5)
    coarse = resample(motion, 0.03)  # 1.0 s is not a multiple: stop at 0.99 s
    assert coarse.time[-1] == pytest.approx(0.99) and coarse.time.size == 34
    np.testing.assert_allclose(coarse.velocity[:, 1], 2.0, atol=1e-9)
    for bad in (0.0, -0.01, math.nan):
        with pytest.raises(ExcitationError, match=r"dt = .* is invalid"):
            resample(motion, bad)
    with pytest.raises(ExcitationError, match=r"dt = 5.0 s is invalid for a record of 1 s"):
        resample(motion, 5.0)


def test_measured_base_motion_validation() -> None:
    t = np.arange(5, dtype=np.float64) * 0.1
    ok = np.zeros((5, 4))
    with pytest.raises(ExcitationError, match=r"source = 'accel' is invalid"):
        MeasuredBaseMotion(t, ok, ok, "accel")
    with pytest.raises(ExcitationError, match=r"displacement has shape \(5, 3\)"):
        MeasuredBaseMotion(t, np.zeros((5, 3)), ok, "displacement")
    with pytest.raises(ExcitationError, match=r"time is not uniformly sampled"):
        uneven = np.array([0, 0.1, 0.2, 0.35, 0.4], dtype=np.float64)
        MeasuredBaseMotion(uneven, ok, ok, "displacement")
    with pytest.raises(ExcitationError, match=r"strictly increasing"):
        MeasuredBaseMotion(t[::-1].copy(), ok, ok, "displacement")


# -------------------------------------------------------------------- file errors


def _good_rows(n: int = 6, dt: float = 0.01) -> list[str]:
    return [f"{k * dt:.3f},0.001,0.002,0.003,0.004" for k in range(n)]


def _file(tmp_path: Path, lines: list[str], name: str = "mounts.csv") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _error(path: Path, **kwargs: float) -> str:
    with pytest.raises(ExcitationFileError) as info:
        load_base_motion_csv(path, **kwargs)
    message = str(info.value)
    assert path.name in message
    return message


def test_missing_file(tmp_path: Path) -> None:
    message = _error(tmp_path / "nowhere.csv")
    assert "no such file" in message


def test_directory_instead_of_file(tmp_path: Path) -> None:
    (tmp_path / "dir.csv").mkdir()
    assert "is a directory" in _error(tmp_path / "dir.csv")


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.csv"
    path.write_text("", encoding="utf-8")
    message = _error(path)
    assert "is empty (0 bytes)" in message and "t,q1,q2,q3,q4" in message


def test_only_comments_no_header(tmp_path: Path) -> None:
    message = _error(_file(tmp_path, ["# just", "# comments", ""]))
    assert "no header found (3 lines" in message and "t,a1,a2,a3,a4" in message


def test_wrong_header(tmp_path: Path) -> None:
    message = _error(_file(tmp_path, ["# c", "time,x1,x2,x3,x4", *_good_rows()]))
    assert "line 2:" in message
    assert "'time,x1,x2,x3,x4'" in message  # what was found
    assert "'t,q1,q2,q3,q4'" in message and "'t,a1,a2,a3,a4'" in message  # what is valid


def test_missing_header_data_first(tmp_path: Path) -> None:
    message = _error(_file(tmp_path, _good_rows()))
    assert "line 1:" in message and "'0.000,0.001,0.002,0.003,0.004'" in message
    assert "expected exactly" in message


def test_mixed_header(tmp_path: Path) -> None:
    message = _error(_file(tmp_path, ["t,q1,q2,a3,a4", *_good_rows()]))
    assert "line 1:" in message and "'t,q1,q2,a3,a4'" in message


def test_header_without_data(tmp_path: Path) -> None:
    message = _error(_file(tmp_path, ["# c", "t,q1,q2,q3,q4", ""]))
    assert "line 2:" in message and "no data rows" in message


def test_wrong_number_of_fields(tmp_path: Path) -> None:
    rows = _good_rows()
    rows[3] = "0.030,0.001,0.002,0.003"
    message = _error(_file(tmp_path, ["#c", "t,q1,q2,q3,q4", *rows]))
    assert "line 6:" in message  # comment, header, rows 0..3
    assert "expected 5 comma-separated fields" in message and "found 4" in message
    assert "'0.030,0.001,0.002,0.003'" in message


def test_text_instead_of_number(tmp_path: Path) -> None:
    rows = _good_rows()
    rows[2] = "0.020,0.001,abc,0.003,0.004"
    message = _error(_file(tmp_path, ["t,q1,q2,q3,q4", *rows]))
    assert "line 4:" in message and "column 'q2'" in message and "'abc'" in message


def test_empty_field(tmp_path: Path) -> None:
    rows = _good_rows()
    rows[1] = "0.010,,0.002,0.003,0.004"
    message = _error(_file(tmp_path, ["t,q1,q2,q3,q4", *rows]))
    assert "line 3:" in message and "column 'q1'" in message and "found ''" in message


@pytest.mark.parametrize("bad", ["nan", "inf", "-Infinity"])
def test_non_finite_value(tmp_path: Path, bad: str) -> None:
    rows = _good_rows()
    rows[4] = f"0.040,0.001,0.002,0.003,{bad}"
    message = _error(_file(tmp_path, ["t,a1,a2,a3,a4", *rows]))
    assert "line 6:" in message and "column 'a4'" in message and f"'{bad}'" in message
    assert "not finite" in message


def test_time_not_increasing(tmp_path: Path) -> None:
    rows = _good_rows(8)
    rows[5] = "0.035,0.001,0.002,0.003,0.004"  # goes back from 0.040
    message = _error(_file(tmp_path, ["t,q1,q2,q3,q4", *rows]))
    assert "line 7:" in message and "0.035" in message and "0.04" in message
    assert "strictly increasing" in message


def test_time_repeated(tmp_path: Path) -> None:
    rows = _good_rows(8)
    rows[3] = rows[2]
    message = _error(_file(tmp_path, ["t,q1,q2,q3,q4", *rows]))
    assert "line 5:" in message and "0.02" in message and "strictly increasing" in message


def test_time_not_uniform(tmp_path: Path) -> None:
    rows = _good_rows(10)
    del rows[6]  # a dropped sample: step 0.02 s from 0.05 to 0.07
    message = _error(_file(tmp_path, ["# c", "t,q1,q2,q3,q4", *rows]))
    assert "line 9:" in message  # the row holding t = 0.07
    assert "time step 0.02 s" in message and "0.07" in message and "0.01 s" in message
    assert "uniformly sampled" in message


def test_rounded_timestamps_are_accepted(tmp_path: Path) -> None:
    t = 1234.5678 + np.arange(3000) / 1024.0  # microsecond stamps of a 1024 Hz logger
    rows = [f"{x:.6f},0,0,0,0" for x in t]
    motion = load_base_motion_csv(_file(tmp_path, ["t,q1,q2,q3,q4", *rows]))
    assert motion.dt == pytest.approx(1 / 1024.0, rel=1e-6)
    np.testing.assert_allclose(motion.time, t, atol=1e-6)  # the exact grid behind the stamps


def test_jitter_beyond_stamp_rounding_is_rejected(tmp_path: Path) -> None:
    t = np.arange(50) / 1024.0
    t[20] += 3e-6  # 3 us late, printed with 9 decimals: not rounding
    rows = [f"{x:.9f},0,0,0,0" for x in t]
    message = _error(_file(tmp_path, ["#", "#", "t,q1,q2,q3,q4", *rows]))
    assert "line 24:" in message and f"{t[20]:.9f}".rstrip("0") in message
    assert "dt_rtol = 1e-06" in message
    # A looser tolerance accepts it.
    motion = load_base_motion_csv(_file(tmp_path, ["t,q1,q2,q3,q4", *rows], "ok.csv"), dt_rtol=1e-2)
    assert motion.time.size == 50


def test_coarse_stamps_still_catch_a_dropped_sample(tmp_path: Path) -> None:
    rows = [f"{k * 0.001:.3f},0,0,0,0" for k in range(20) if k != 12]
    message = _error(_file(tmp_path, ["t,q1,q2,q3,q4", *rows]))
    assert "line 14:" in message and "0.013" in message and "time step 0.002 s" in message
    assert "line 13 " in message  # where the previous stamp 0.011 s is


def test_too_few_samples(tmp_path: Path) -> None:
    message = _error(_file(tmp_path, ["#c", "t,q1,q2,q3,q4", *_good_rows(3)]))
    assert "only 3 data rows (lines 3-5)" in message and "line 5:" in message
    assert "at least 4" in message


def test_acceleration_record_too_short_for_highpass(tmp_path: Path) -> None:
    lines = ["t,a1,a2,a3,a4", *_good_rows(101)]  # 1 s
    message = _error(_file(tmp_path, lines))
    assert "lasts 1 s (lines 2-102)" in message and "highpass_hz = 0.2" in message
    assert "5 s" in message
    motion = load_base_motion_csv(_file(tmp_path, lines, "ok.csv"), highpass_hz=2.0)
    assert motion.source == "acceleration"


def test_highpass_above_nyquist_of_file(tmp_path: Path) -> None:
    message = _error(_file(tmp_path, ["t,a1,a2,a3,a4", *_good_rows(101)]), highpass_hz=60.0)
    assert "highpass_hz = 60.0" in message and "Nyquist frequency 50 Hz" in message


def test_bad_parameters() -> None:
    with pytest.raises(ExcitationError, match=r"highpass_hz = 0.0 is invalid"):
        load_base_motion_csv("unused.csv", highpass_hz=0.0)
    with pytest.raises(ExcitationError, match=r"dt_rtol = nan is invalid"):
        load_base_motion_csv("unused.csv", dt_rtol=math.nan)


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.csv"
    path.write_bytes(b"t,q1,q2,q3,q4\n0.0,0,0,0,0\n0.1,\xb5,0,0,0\n")
    message = _error(path)
    assert "line 3:" in message and "0xb5" in message


def test_crlf_bom_blank_lines_and_spaces(tmp_path: Path) -> None:
    path = tmp_path / "windows.csv"
    body = "\r\n".join(
        [
            "# logger export",
            "",
            "t, q1, q2, q3, q4",
            *[f" {k * 0.01:.2f} , 0.001, 0.002 ,0.003,0.004 " for k in range(6)],
            "",
        ]
    )
    path.write_bytes(b"\xef\xbb\xbf" + body.encode("utf-8"))
    motion = load_base_motion_csv(path)
    assert motion.time.size == 6
    np.testing.assert_allclose(motion.displacement[0], [0.001, 0.002, 0.003, 0.004])
    np.testing.assert_allclose(motion.velocity, 0.0, atol=1e-12)
    # Line numbers still count CRLF lines: break row 4 (file line 7).
    broken = body.replace(" 0.03 , 0.001", " 0.03 , x1")
    path.write_bytes(broken.encode("utf-8"))
    message = _error(path)
    assert "line 7:" in message and "'x1'" in message


def test_a_file_at_the_twins_rate_is_not_resampled_whatever_its_clock(tmp_path: Path) -> None:
    # A field logger stamps with its wall clock (~1.7e9 s): t[1] - t[0] of such stamps is
    # off by ulp(1.7e9) ~ 2e-7 s, 2e-4 of a 1 kHz step, yet the file is at the twin's rate
    # and its samples are used as they are, as for the same file stamped from 0.
    from vib_twin.config import as_float
    from vib_twin.systems.base import load_values
    from vib_twin.systems.cab_seat import CabSeatSystem, CabSeatTwin

    k = np.arange(6000, dtype=np.float64)
    acc = np.column_stack([np.sin(2 * np.pi * f * k / 1000.0) for f in (2.0, 3.0, 5.0, 7.0)])
    for start in (0.0, 1.7e9):
        path = _write(tmp_path / f"a{start:g}.csv", "t,a1,a2,a3,a4", start + k / 1000.0, acc)
        twin = CabSeatTwin(load_values(CabSeatSystem(), None, {"excitation_file": str(path)}))
        file = load_base_motion_csv(
            path, highpass_hz=as_float(twin.values, "excitation_highpass"),
            drift_removal=str(twin.values["drift_removal"]),
        )  # fmt: skip
        motion = twin.base_motion()
        assert twin.dt == 1e-3 and motion.time.size == file.time.size, start
        np.testing.assert_array_equal(motion.displacement, file.displacement, err_msg=f"{start}")
