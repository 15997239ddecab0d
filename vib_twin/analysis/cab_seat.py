"""Analysis of cab-seat runs: the paper's total power 0-50 Hz, spectra, ISO 2631-1."""

from __future__ import annotations

from typing import Any

import numpy as np

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.iso2631 import Weighting, whole_body_metrics
from vib_twin.analysis.run import run_header, title
from vib_twin.analysis.spectra import peak_frequencies, rms, total_power, welch_psd
from vib_twin.bag.reader import IMU, Bag
from vib_twin.models.cab_seat import CabSeatResponse
from vib_twin.models.linear import FloatArray

BAND_HZ = (0.0, 50.0)  # the paper's optimisation band
SEAT_IMU = "/seat/imu"
CAB_IMU = "/cab/imu"


def sample_rate(stamp_ns: Any, topic: str) -> float:
    """Rate of a uniformly stamped series; refuses gaps and jitter (they bias the PSD)."""
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    if stamps.size < 16:
        raise AnalysisError(f"{topic}: {stamps.size} samples; at least 16 are needed")
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0))
        raise AnalysisError(f"{topic}: stamps not strictly increasing at message {bad + 1}")
    dt = float(np.median(steps))
    if np.max(np.abs(steps - dt)) > max(2.0, 1e-3 * dt):
        bad = int(np.argmax(np.abs(steps - dt)))
        raise AnalysisError(
            f"{topic}: non-uniform stamps (step {steps[bad]} ns at message {bad + 1}, "
            f"median {dt:.0f} ns); spectra need uniform sampling"
        )
    return 1e9 / dt


def signal_summary(signal: FloatArray, fs: float) -> dict[str, Any]:
    psd = welch_psd(signal, fs)
    band = psd.frequency_hz <= BAND_HZ[1]
    return {
        "rms": rms(signal),
        "total_power_0_50hz": total_power(signal, fs, *BAND_HZ),
        "peak_frequencies_hz": peak_frequencies(psd, count=3, f_low=0.5, f_high=BAND_HZ[1]),
        # Welch PSD over the paper's band, (units)^2/Hz, Hann, 50 % overlap
        "psd_0_50hz": {
            "frequency_hz": psd.frequency_hz[band].tolist(),
            "psd": psd.psd[band].tolist(),
            "resolution_hz": psd.resolution_hz,
        },
    }


def response_total_power(response: CabSeatResponse, fs: float) -> dict[str, float]:
    """Total power 0-50 Hz of seat and cab accelerations (paper Figs. 5-8).

    ``objective`` is seat + cab vertical power (both (m/s^2)^2): the paper's "sum of seat
    and cab accelerations"; roll and pitch powers are in (rad/s^2)^2 and reported apart.
    """
    names = {"seat_z": 3, "cab_z": 0, "cab_roll": 1, "cab_pitch": 2}
    result = {
        f"{name}_total_power": total_power(response.acceleration[:, i], fs, *BAND_HZ)
        for name, i in names.items()
    }
    result["objective"] = result["seat_z_total_power"] + result["cab_z_total_power"]
    return result


def _analyze_imu(bag: Bag, topic: str) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """One IMU topic's entry, and the seat's ISO 2631-1 metrics (None for other topics).

    Only the fields analysed are read, and the series is dropped when this returns: the
    memory of one topic's needed columns, not of the bag (streaming analysis, issue 6).
    """
    fields = ["linear_acceleration"] + (["angular_velocity"] if topic == CAB_IMU else [])
    series = bag.imu(topic, fields)  # every sample finite and physical (the reader checks)
    fs = sample_rate(series.stamp_ns, f"bag {bag.path}: {topic}")
    entry: dict[str, Any] = {
        "sample_rate_hz": fs,
        "samples": int(series.stamp_ns.size),
        "duration_s": float((series.stamp_ns[-1] - series.stamp_ns[0]) * 1e-9),
    }
    acceleration, angular_velocity = series.linear_acceleration, series.angular_velocity
    del series  # the stamps are done with
    entry["linear_acceleration"] = {
        axis: signal_summary(acceleration[:, i], fs) for i, axis in enumerate("xyz")
    }
    if topic == CAB_IMU:
        # Roll and pitch accelerations (paper Fig. 5) from the gyro rates, an axis at a time.
        entry["angular_acceleration"] = {
            axis: signal_summary(np.gradient(angular_velocity[:, i], 1.0 / fs), fs)
            for i, axis in enumerate("xy")
        }
    iso = None
    if topic == SEAT_IMU:
        # Twin runs start from static equilibrium: weight from rest, skip nothing.
        try:
            metrics = whole_body_metrics(acceleration[:, 2], fs, Weighting.WK, start_at_rest=True)
        except AnalysisError as exc:
            raise AnalysisError(f"bag {bag.path}: {topic} vertical, ISO 2631-1: {exc}") from None
        iso = metrics.as_dict()
    return entry, iso


def analyze_bag(bag: Bag) -> dict[str, Any]:
    """Per IMU topic: rate, r.m.s., total power, peaks; seat vertical ISO 2631-1 metrics.

    Every sensor_msgs/Imu topic is analysed; topics of other types (or of a type this ROS
    installation does not know) are left alone. /seat/imu and /cab/imu must be Imu.
    """
    info = bag.topics
    for topic in (SEAT_IMU, CAB_IMU):
        if topic in info and info[topic][0] != IMU:
            raise AnalysisError(
                f"bag {bag.path}: {topic} is {info[topic][0]}; a cab-seat bag records it as {IMU}"
            )
    result = run_header(bag) | {"topics": {}}
    # one topic at a time (a pass over the bag each), so only one topic's columns are held
    for topic in sorted(t for t, (msgtype, _) in info.items() if msgtype == IMU):
        entry, iso = _analyze_imu(bag, topic)
        result["topics"][topic] = entry
        if iso is not None:
            result["seat_vertical_iso2631"] = iso
    if not result["topics"]:
        raise AnalysisError(f"bag {bag.path} has no sensor_msgs/msg/Imu topic to analyse")
    return result


def summary(result: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    lines = [title(result)]
    for topic, entry in result["topics"].items():
        z = entry["linear_acceleration"]["z"]
        peaks = ", ".join(f"{f:.2f}" for f in z["peak_frequencies_hz"])
        lines.append(
            f"  {topic}: {entry['samples']} samples at {entry['sample_rate_hz']:.1f} Hz; "
            f"vertical r.m.s. {z['rms']:.4f} m/s^2, total power 0-50 Hz "
            f"{z['total_power_0_50hz']:.5f} (m/s^2)^2, peaks [{peaks}] Hz"
        )
    iso = result.get("seat_vertical_iso2631")
    if iso:
        lines.append(
            f"  seat ISO 2631-1 (Wk): a_w {iso['a_w']:.4f} m/s^2, MTVV {iso['mtvv']:.4f} m/s^2, "
            f"VDV {iso['vdv']:.4f} m/s^1.75, crest factor {iso['crest_factor']:.2f}, "
            f"A(8) {iso['a8']:.4f} m/s^2: {iso['verdict']}"
        )
    return "\n".join(lines)
