"""``modal_tracker`` (issue 16): the modes of a window against a reference, and a replay into the
node giving ``vib-twin identify --window --step``'s numbers on the same windows.

Records: the cab driven by independent broadband base motion at its mounts (scenario
``broadband_mounts`` with an excitation seed each; 12 s for the reference, 9 s for the others,
at 250 Hz: a band to 46 Hz needs 161 Hz, and few messages keep the live replay short) with
white IMU noise at the twin's stated variances. The reference is
``identify --json`` of one nominal record; the levels are judged on another nominal record
(another excitation and noise seed) and on one whose four mounts are 0.8 x as stiff.
"""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, StderrLines, exe, stop, vib_twin
from test_live_cab_seat import read_bag

from vib_twin.analysis.identification import IdentifiedMode
from vib_twin.analysis.modal_status import mode_statuses, pair_reference, read_reference
from vib_twin.analysis.monitor import Level
from vib_twin.calibration.measured_modes import MeasuredMode

BAND = ("10", "46")  # roll, pitch and heave (the seat's mode, zeta 0.7, needs minutes)
SOFT = 0.8 * 3693500.0  # N/m, each mount 0.8 x the packaged stiffness


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("tracker")
    scenarios = root / "scenarios.yaml"  # broadband_mounts with an excitation seed each
    scenarios.write_text(
        (ROOT / "config" / "cab_seat_scenarios.yaml").read_text()
        + "".join(
            f"mounts_{k}:\n  road: broadband\n  speed: 1.0\n  psd: 0.0051\n  f_low: 1.0\n"
            f"  f_high: 50.0\n  duration: {seconds}\n  seed: {k}\n"
            for k, seconds in ((1, 12.0), (2, 9.0), (3, 9.0))
        )
    )
    sets = {
        "reference": ["noise_seed=1"],
        "nominal": ["noise_seed=2"],
        "soft": ["noise_seed=3", f"mount_stiffness=[{SOFT},{SOFT},{SOFT},{SOFT}]"],
    }
    out = {}
    for k, (name, values) in enumerate(sets.items(), start=1):
        out[name] = root / name
        vib_twin(
            "simulate", "cab_seat", "--scenario", f"mounts_{k}", "--set", "rate_hz=250",
            "--set", f"scenarios_file={scenarios}", *(a for v in values for a in ("--set", v)),
            "--out", str(out[name]),
        )  # fmt: skip
    reference = root / "reference.json"
    reference.write_text(
        vib_twin("identify", str(out["reference"]), "--band", *BAND, "--json").stdout
    )
    out["reference.json"] = reference
    return out


def _modes(doc: dict[str, Any]) -> list[IdentifiedMode]:
    return [
        IdentifiedMode(
            m["frequency_hz"],
            m["damping_ratio"],
            m["frequency_std_hz"],
            m["damping_std"],
            m["shape"],
            0,
        )  # fmt: skip
        for m in doc["modes"]
    ]


def _identified(bag: Path) -> list[IdentifiedMode]:
    return _modes(json.loads(vib_twin("identify", str(bag), "--band", *BAND, "--json").stdout))


def _model_poles(tmp_path: Path, *sets: str) -> list[float]:
    """|s| / 2 pi of the model's oscillatory poles above the band's bottom (10 Hz)."""
    path = tmp_path / "model_modes.json"
    path.write_text(vib_twin("modes", "cab_seat", *sets, "--json").stdout)
    return sorted(m.frequency_hz for m in read_reference(path) if m.frequency_hz > float(BAND[0]))


def test_a_softened_mount_is_an_error_on_the_modes_it_moves(
    records: dict[str, Path], tmp_path: Path
) -> None:
    reference = read_reference(records["reference.json"])
    assert len(reference) == 3  # roll, pitch, heave
    nominal = mode_statuses(_identified(records["nominal"]), reference)
    soft = mode_statuses(_identified(records["soft"]), reference)
    # another record of the same cab: every mode within 2 sigma of the reference
    assert [s.level for s in nominal] == [Level.OK] * 3, [s.message for s in nominal]
    # 0.8 x the stiffness moves each cab mode by about sqrt(0.8) - 1 = -10.6 %, far beyond
    # the tenths of a per cent the bootstrap sigma of 12 s states
    assert [s.level for s in soft] == [Level.ERROR] * 3, [s.message for s in soft]
    # the shift is the model's own: |s| of its poles, softened against nominal, within 5
    # combined sigma and twice the identification's bias bound (test_identify: 0.05 % of f)
    nominal_poles = _model_poles(tmp_path)
    soft_poles = _model_poles(tmp_path, "--set", f"mount_stiffness=[{SOFT},{SOFT},{SOFT},{SOFT}]")
    for s, ref, f0, f1 in zip(soft, reference, nominal_poles, soft_poles, strict=True):
        shift, want = float(s.values["deviation_hz"]), (f1 / f0 - 1.0) * ref.frequency_hz
        sigma = shift / float(s.values["deviation_sigma"])
        assert abs(shift - want) <= 5 * sigma + 2 * 5e-4 * ref.frequency_hz, s.message
        assert float(s.values["mac"]) > 0.9  # paired by shape: the same mode, moved
    assert soft[0].name.startswith("modal_tracker: mode 1 (")


def _ref(f: float, sigma: float | None = None, **kw: Any) -> MeasuredMode:
    return MeasuredMode(f, sigma, **kw)


def _mode(f: float, sigma: float, shape: dict[str, float] | None = None) -> IdentifiedMode:
    return IdentifiedMode(f, 0.02, sigma, 0.001, shape or {}, 0)


def test_levels_are_bounded_by_n_warn_and_n_error_sigma() -> None:
    # combined sigma sqrt(0.03^2 + 0.04^2) = 0.05 Hz: 1.9, 2.5 and 3.1 sigma off
    reference = [_ref(10.0, 0.03), _ref(20.0, 0.03), _ref(30.0, 0.03)]
    window = [_mode(10.0 + 1.9 * 0.05, 0.04), _mode(20.0 - 2.5 * 0.05, 0.04),
              _mode(30.0 + 3.1 * 0.05, 0.04)]  # fmt: skip
    statuses = mode_statuses(window, reference)
    assert [s.level for s in statuses] == [Level.OK, Level.WARN, Level.ERROR]
    assert [float(s.values["deviation_sigma"]) for s in statuses] == pytest.approx([1.9, -2.5, 3.1])
    wider = mode_statuses(window, reference, n_warn=3.0, n_error=4.0)
    assert [s.level for s in wider] == [Level.OK, Level.OK, Level.WARN]
    # no sigma stated: 1 % of the reference frequency, as calibrate takes it
    (default,) = mode_statuses([_mode(10.25, float("nan"))], [_ref(10.0)])
    assert float(default.values["deviation_sigma"]) == pytest.approx(2.5)
    assert default.level == Level.WARN
    # damping counts where the reference states its sigma
    (damped,) = mode_statuses([_mode(10.0, 0.01)], [_ref(10.0, 0.01, damping_ratio=0.03,
                                                         damping_std=0.002)])  # fmt: skip
    assert float(damped.values["damping_deviation_sigma"]) == pytest.approx(
        -0.01 / math.hypot(0.002, 0.001)
    )
    assert damped.level == Level.ERROR


def test_a_reference_mode_not_identified_is_a_warning_and_shapes_pair_first() -> None:
    x, z = {"/cab/imu x": 1.0, "/cab/imu z": 0.1}, {"/cab/imu x": 0.1, "/cab/imu z": 1.0}
    reference = [_ref(17.0, 0.01, shape=x), _ref(22.0, 0.01), _ref(36.0, 0.01, shape=z)]
    # the heave mode shifted below where pitch was: frequency order alone would mis-pair it
    window = [_mode(17.0, 0.01, x), _mode(21.0, 0.01, z)]
    assert pair_reference(reference, window) == [0, None, 1]
    statuses = mode_statuses(window, reference)
    assert statuses[1].level == Level.WARN and "not identified" in statuses[1].message
    assert statuses[1].name == "modal_tracker: mode 2 (no shape)"
    assert statuses[2].name == "modal_tracker: mode 3 (/cab/imu z)"
    assert statuses[2].level == Level.ERROR  # 15 sigma off, but found by its shape


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_replay_into_the_tracker_gives_identify_windows(
    records: dict[str, Path], tmp_path: Path, ros_env: dict[str, str]
) -> None:
    bag, reference = records["nominal"], records["reference.json"]
    diagnostics = tmp_path / "diagnostics"
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(diagnostics), "/diagnostics"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    # all three at once: the tracker subscribes once the recorder listens on /diagnostics,
    # and the player plays once the tracker subscribed
    tracker = subprocess.Popen(
        [exe("modal_tracker"), "--ros-args", "-p", "topics:=[/cab/imu, /seat/imu]",
         "-p", "input_topic:=/cab/mounts", "-p", "window_s:=6.0", "-p", "step_s:=3.0",
         "-p", f"band:=[{BAND[0]}.0, {BAND[1]}.0]", "-p", f"reference:={reference}",
         "-p", "wait_for_subscribers:=1", "-p", "wait_timeout:=60.0"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    player = subprocess.Popen(
        [exe("bag_player"), str(bag), "--rate", "8", "--wait-for-subscribers", "1",
         "--wait-timeout", "60", "--discovery-settle", "0",
         "--topics", "/cab/imu", "/seat/imu", "/cab/mounts"],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    tracker_log, player_log, _ = StderrLines(tracker), StderrLines(player), StderrLines(rec)
    try:
        assert player.wait(timeout=120) == 0, player_log.text()
        tracker_log.wait_for("window 1 (", timeout=120)  # 0-6 and 3-9 s
        time.sleep(0.3)  # for the recorder to take it off the wire
    finally:
        stop(player, tracker, rec)
    assert tracker.returncode == 0, tracker_log.text()
    arrays = read_bag(diagnostics)["/diagnostics"]
    expected = json.loads(
        vib_twin("identify", str(bag), "--band", *BAND, "--window", "6", "--step", "3",
                 "--json").stdout
    )  # fmt: skip
    assert len(arrays) == len(expected) == 2
    ref_modes = read_reference(reference)
    for k, (array, doc) in enumerate(zip(arrays, expected, strict=True)):
        head, *modes = array.status
        window = _values(head)
        assert head.name == "modal_tracker: window" and int(float(window["window"])) == k
        assert float(window["window_start_s"]) == pytest.approx(3.0 * k, abs=1e-9)
        assert int(float(window["samples"])) == 6 * 250
        assert float(window["rejected_messages"]) == float(window["dropped_samples"]) == 0
        # the same statuses as the window's identify result judged offline: the same
        # function (identify_window) of the same float64 samples, with the same libraries,
        # environment (BLAS threads) and bootstrap seed, so the same floats, bit for bit;
        # repr round-trips them through the message
        want = mode_statuses(_modes(doc), ref_modes)
        assert [m.name for m in modes] == [s.name for s in want]
        assert [int(m.level) for m in modes] == [int(s.level) for s in want]
        for got, s in zip(modes, want, strict=True):
            values = _values(got)
            for key in ("frequency_hz", "damping_ratio", "frequency_std_hz", "damping_std",
                        "deviation_hz", "deviation_sigma"):  # fmt: skip
                assert float(values[key]) == s.values[key], key


@pytest.mark.parametrize(
    ("params", "fragment"),
    [
        (["n_warn:=5.0", "n_error:=3.0"], "n_warn = 5 > n_error = 3"),
        (["reference:=/no/such/modes.json"], "reference /no/such/modes.json"),
    ],
)
def test_bad_parameters_are_one_line_exit_2(
    params: list[str], fragment: str, refusing_node_env: dict[str, str]
) -> None:
    args = [a for p in params for a in ("-p", p)]
    result = subprocess.run(
        [exe("modal_tracker"), "--ros-args", *args],
        env=refusing_node_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and fragment in result.stderr, result.stderr
