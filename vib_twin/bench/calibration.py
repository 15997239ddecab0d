"""Figures of ``calibrate`` and ``identify`` (issue 16): the coverage of the fit's 95 %
intervals, the fit beside a plain ``least_squares`` on ``solve_ivp``, the wall of a 30 s cab
calibration as a user runs it, and ``identify``'s peak memory on a long record beside a short one.

The measurements are the cab model's own: ``broadband_mounts`` run with hidden parameters
(:data:`HIDDEN`) and the twin's stated IMU noise (``noise_seed``), written to a bag the way
``vib-twin simulate`` writes it; the fit starts from the defaults, as the command does.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vib_twin.bench.figures import Check, Figure, figure
from vib_twin.bench.peak_rss import PEAK_LINE
from vib_twin.bench.procs import BenchError, Children, executable, run_once
from vib_twin.bench.sizes import Sizes
from vib_twin.calibration.fit import Z95
from vib_twin.config import ParameterValue

SYSTEM = "cab_seat"
SCENARIO = "broadband_mounts"
HIDDEN = {  # the "real" cab: every value off its default (12900, 677, 3.6935e6, 1558.7)
    "seat_stiffness": 14000.0,
    "seat_damping": 600.0,
    "mount_stiffness": 3.3e6,
    "mount_damping": 1800.0,
}
PARAMS = tuple(HIDDEN)  # --param: the scalars, and one factor common to the four mounts
IDENTIFY_BAND = ("10", "45")  # roll, pitch, heave: the band a short record resolves
BOOTSTRAP = 200  # replicates of calibrate's block bootstrap (its default)
# least_squares' forward-difference step in ln factor for the plain fit: at its default
# (1.5e-8) solve_ivp's error at rtol 1e-6 is the Jacobian, and the fit stalls at the start
DIFF_STEP = 1e-3


def _values(overrides: Mapping[str, Any]) -> dict[str, ParameterValue]:
    from vib_twin.systems import get_system, load_values

    return load_values(get_system(SYSTEM), None, overrides)


def cab_bag(path: Path, duration_s: float, noise_seed: int) -> Path:
    """A bag of the hidden cab on broadband mount motion, as ``vib-twin simulate cab_seat
    --scenario broadband_mounts --duration D --noise-seed N --set ...`` writes it."""
    from vib_twin.bag.run_writer import write_run
    from vib_twin.systems import get_system

    system = get_system(SYSTEM)
    values = _values(
        {**HIDDEN, "scenario": SCENARIO, "duration": duration_s, "noise_seed": noise_seed}
    )
    types = {spec.name: spec.msgtype for spec in system.topics()}
    write_run(path, system.run(values), types, set(types))
    return path


def _record(bag_path: Path, start: Mapping[str, ParameterValue]) -> Any:
    from vib_twin.bag.reader import Bag
    from vib_twin.calibration.cab_record import read_cab_record

    with Bag(bag_path) as bag:
        return read_cab_record(bag, start)


def _time_fit(start: dict[str, ParameterValue], records: list[Any]) -> Any:
    from vib_twin.calibration.groups import parse_groups
    from vib_twin.calibration.time_fit import TimeFit
    from vib_twin.systems import get_system

    groups = parse_groups(PARAMS, get_system(SYSTEM).schema.specs, start)
    return TimeFit(start, groups, records)


def _hidden_factor(row: Mapping[str, Any]) -> float:
    """The factor that takes the parameter's start to its hidden value."""
    initial = row["initial"][0] if isinstance(row["initial"], list) else row["initial"]
    return HIDDEN[row["name"]] / float(initial)


# ------------------------------------------------------------------ interval coverage


def coverage_figure(sizes: Sizes, work: Path) -> Figure:
    """Share of the 95 % intervals (sensitivities' sandwich) that hold the hidden value, over
    ``sizes.calibrate_coverage_seeds`` noise seeds; the bootstrap's share in the note."""
    start = _values({})
    hits = {"sensitivity": 0, "bootstrap": 0}
    total = 0
    worst = 0.0  # largest |error| in sd of the sandwich
    for seed in range(sizes.calibrate_coverage_seeds):
        bag = cab_bag(work / f"coverage_{seed}", sizes.calibrate_coverage_s, seed)
        record = _record(bag, start)
        shutil.rmtree(bag)
        doc = _time_fit(start, [record]).run(bootstrap=BOOTSTRAP, seed=seed)
        boot = {p["name"]: p for p in doc["fit"]["bootstrap"]["parameters"]}
        for row in doc["parameters"]:
            truth = _hidden_factor(row)
            lo, hi = row["factor_ci95"]
            hits["sensitivity"] += lo <= truth <= hi
            blo, bhi = boot[row["name"]]["factor_ci95"]
            hits["bootstrap"] += blo <= truth <= bhi
            sd = (math.log(hi) - math.log(lo)) / (2 * Z95)
            worst = max(worst, abs(math.log(row["factor"] / truth)) / sd)
            total += 1
    share = 100.0 * hits["sensitivity"] / total
    # a binomial share's sd at the nominal 95 %: how far the count may fall by chance
    spread = 100.0 * math.sqrt(0.95 * 0.05 / total)
    return figure(
        "calibrate_interval_coverage_percent",
        share,
        "%",
        90.0,
        Check.VALUE_BETWEEN,
        upper=99.0,
        note=f"{hits['sensitivity']}/{total} sensitivity (sandwich A^-1 J^T D J A^-1) 95 % "
        f"intervals hold the hidden value; block bootstrap ({BOOTSTRAP} replicates): "
        f"{hits['bootstrap']}/{total}; {sizes.calibrate_coverage_seeds} noise seeds x "
        f"{len(PARAMS)} parameters ({', '.join(PARAMS)}), each a TimeFit of "
        f"{sizes.calibrate_coverage_s:g} s of {SCENARIO} at 1 kHz from the defaults; "
        f"largest error {worst:.2f} sd; a share's sd at 95 % is {spread:.1f} points here "
        f"(more: a seed's four intervals are correlated); the base motion is the scenario's "
        f"(its phases fixed), the noise new per seed: coverage over the sensor noise",
    )


# ------------------------------------------------------------------ beside solve_ivp


class PlainCab:
    """The cab fit written plainly: ``M z'' + C z' + K z = C_b q' + K_b q`` (the model's
    matrices at each parameter set) integrated by ``solve_ivp`` RK45 with q, q' linear
    between the record's samples, from static equilibrium over q[0] at rest; the residual
    whitened by each channel's measured sd, as calibrate's."""

    def __init__(self, fit: Any, record: Any, rtol: float) -> None:
        self.fit = fit
        self.record = record
        self.rtol = rtol
        self.scale = record.measured.std(axis=0)
        self.nfev = 0
        self.solves = 0

    def predict(self, values: Mapping[str, ParameterValue]) -> np.ndarray:
        from scipy.integrate import solve_ivp

        from vib_twin.models.cab_seat import (
            CabSeatModel,
            body_angular_velocity,
            imu_specific_force,
        )
        from vib_twin.systems.cab_seat import parameters_from

        model = CabSeatModel(parameters_from(values))
        m_inv = np.linalg.inv(model.mass_matrix)
        c, k = m_inv @ model.damping_matrix, m_inv @ model.stiffness_matrix
        cb, kb = m_inv @ model.base_damping, m_inv @ model.base_stiffness
        t, q, qd = self.record.time, self.record.q, self.record.qdot
        n = c.shape[0]

        def rhs(time_s: float, x: np.ndarray, i: int) -> np.ndarray:
            a = (time_s - t[i]) / (t[i + 1] - t[i])  # the input is linear over [t_i, t_i+1]
            qt, qdt = (1 - a) * q[i] + a * q[i + 1], (1 - a) * qd[i] + a * qd[i + 1]
            z, zd = x[:n], x[n:]
            return np.concatenate([zd, cb @ qdt + kb @ qt - c @ zd - k @ z])

        z0 = np.linalg.solve(model.stiffness_matrix, model.base_stiffness @ q[0])
        states = np.empty((t.size, 2 * n))
        states[0] = np.concatenate([z0, np.zeros(n)])
        atol = self.rtol * np.concatenate([np.full(n, 1e-3), np.full(n, 1e-2)])  # m, rad; /s
        for i in range(t.size - 1):  # one solve per sample interval: no kink inside any
            sol = solve_ivp(rhs, (t[i], t[i + 1]), states[i], "RK45", rtol=self.rtol,
                            atol=atol, args=(i,))  # fmt: skip
            if not sol.success:
                raise BenchError(f"solve_ivp failed at t = {t[i]:g} s: {sol.message}")
            states[i + 1] = sol.y[:, -1]
            self.nfev += int(sol.nfev)
        self.solves += 1
        z, zd = states[:, :n], states[:, n:]
        zdd = (cb @ qd.T + kb @ q.T - c @ zd.T - k @ z.T).T
        roll, pitch = z[:, 1], z[:, 2]
        gyro = body_angular_velocity(roll, zd[:, 2], zd[:, 1])
        seat = imu_specific_force(zdd[:, 3], roll, pitch)[:, 2]
        cab = imu_specific_force(zdd[:, 0], roll, pitch)[:, 2]
        return np.column_stack([seat, cab, gyro[:, 0], gyro[:, 1]])

    def residual(self, x: np.ndarray) -> np.ndarray:
        prediction = self.predict(self.fit.values_at(np.asarray(x, dtype=float)))
        return ((prediction - self.record.measured) / self.scale).ravel()  # type: ignore[no-any-return]


def _best_wall(run: Any, repeats: int) -> float:
    walls = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        walls.append(time.perf_counter() - started)
    return min(walls)


def vs_solve_ivp_figure(sizes: Sizes, work: Path) -> Figure:
    """Record seconds fitted per wall second: calibrate's TimeFit (``run``, intervals and
    all, no bootstrap) beside scipy ``least_squares`` on :class:`PlainCab` from the same start,
    within the same bounds, to the same optimum (each ln factor within 0.1 of calibrate's sd)."""
    import scipy.optimize

    start = _values({})
    duration = sizes.calibrate_ivp_fit_s
    bag = cab_bag(work / "vs_solve_ivp", duration, 1)
    record = _record(bag, start)
    shutil.rmtree(bag)
    fit = _time_fit(start, [record])
    x0 = fit.start()
    fit.residual(x0)  # warm-up: one-off imports and the discretisation's first call
    ours_eval = _best_wall(lambda: fit.residual(x0), sizes.repeats)
    started = time.perf_counter()
    doc = fit.run(bootstrap=0)
    ours_fit = time.perf_counter() - started
    x_ours = np.log([p["factor"] for p in doc["parameters"]])
    lo, hi = np.log([p["factor_ci95"] for p in doc["parameters"]]).T
    sd = (hi - lo) / (2 * Z95)
    plain = PlainCab(_time_fit(start, [record]), record, rtol=1e-6)
    ours_r = fit.residual(x0)
    plain_eval = _best_wall(lambda: plain.residual(x0), 1)
    model_gap = float(np.sqrt(np.mean((plain.residual(x0) - ours_r) ** 2)))
    plain.nfev = plain.solves = 0
    started = time.perf_counter()
    solution = scipy.optimize.least_squares(
        plain.residual, x0, bounds=fit.bounds(), diff_step=DIFF_STEP
    )
    plain_fit = time.perf_counter() - started
    gap = float(np.max(np.abs(solution.x - x_ours) / sd))
    if gap > 0.1:
        raise BenchError(
            f"the plain fit ended {gap:.2f} sd from calibrate's (at most 0.1: not the same fit)"
        )
    return figure(
        "calibrate_vs_solve_ivp_fit",
        duration / ours_fit,
        "record s / wall s",
        20.0,
        Check.RATIO_AT_LEAST,
        baseline=duration / plain_fit,
        baseline_label="scipy.optimize.least_squares (2-point Jacobian, step 1e-3) on "
        "solve_ivp RK45 rtol 1e-6, one solve per sample interval (the input linear in it), "
        "of M z'' + C z' + K z = C_b q' + K_b q",
        note=f"fit of {', '.join(PARAMS)} to {duration:g} s of a noisy 1 kHz {SCENARIO} bag: "
        f"calibrate's TimeFit {ours_fit:.2f} s ({doc['fit']['model_runs']} model runs, "
        f"intervals included) vs {plain_fit:.2f} s ({plain.solves} solve_ivp runs, "
        f"{plain.nfev} RHS calls); same optimum to {gap:.3f} sd; one residual evaluation "
        f"{ours_eval * 1e3:.1f} ms vs {plain_eval * 1e3:.0f} ms "
        f"({plain_eval / ours_eval:.0f}x); the two models' whitened residuals differ by "
        f"{model_gap:.1e} r.m.s. at the start (the noise: ~1e-1 to 1)",
    )


# ------------------------------------------------------------------ the command's wall


def calibrate_wall_figure(sizes: Sizes, work: Path) -> Figure:
    """Wall of ``vib-twin calibrate cab_seat --bag BAG --param ... --json`` as a process
    (start, imports, bag read, fit, 200-replicate bootstrap) on a 1 kHz bag of
    ``sizes.calibrate_wall_record_s``; beside it the process start with the fit's imports."""
    duration = sizes.calibrate_wall_record_s
    bag = cab_bag(work / "calibrate_wall", duration, 2)
    params = [a for p in PARAMS for a in ("--param", p)]
    vib_twin = executable("vib-twin")
    imports = "import vib_twin.cli, vib_twin.calibration.time_fit, vib_twin.bag.reader"
    floor = run_once(work, "imports", [sys.executable, "-c", imports], 120.0)
    argv = [vib_twin, "calibrate", SYSTEM, "--bag", str(bag), *params, "--json"]
    done = run_once(work, "calibrate", argv, 600.0)
    doc = json.loads(done.stdout)
    errors = [abs(float(np.mean(p["value"])) / HIDDEN[p["name"]] - 1) for p in doc["parameters"]]
    shutil.rmtree(bag)
    size = "" if duration >= 30 else f" (a {duration:g} s record at this size; the full run: 30 s)"
    return figure(
        "calibrate_cab_30s_wall_s",
        done.wall_s,
        "s",
        30.0,
        Check.VALUE_BELOW,
        baseline=floor.wall_s,
        baseline_label="python -c 'import vib_twin.cli, ...time_fit, ...reader' (process start)",
        note=f"vib-twin calibrate {SYSTEM} --bag of {duration:g} s at 1 kHz{size}, "
        f"{' '.join(params)} --json (serial backend, {BOOTSTRAP}-replicate bootstrap): "
        f"{done.wall_s:.2f} s wall, {doc['fit']['model_runs']} model runs; largest error "
        f"{100 * max(errors):.2f} % of the hidden values",
    )


# ------------------------------------------------------------------ identify's memory


def identify_memory_figure(sizes: Sizes, work: Path) -> Figure:
    """Peak RSS of ``vib-twin identify BAG --band 10 45 --json`` on a long record beside the
    same on a shorter one (both through :mod:`vib_twin.bench.peak_rss`, run side by side:
    memory, not time, is measured). Below ~60 s the peak still grows with the record (the
    imports' and the fixed sums' allocations settle), so the short record is 60 s where the
    figure is judged."""
    long_s, short_s = sizes.identify_long_s, sizes.identify_short_s
    bags = {
        "long": cab_bag(work / "identify_long", long_s, 4),
        "short": cab_bag(work / "identify_short", short_s, 4),
    }
    vib_twin = executable("vib-twin")
    peaks: dict[str, float] = {}
    walls: dict[str, float] = {}
    launcher = [sys.executable, "-m", "vib_twin.bench.peak_rss", vib_twin, "identify"]
    with Children(work) as children:
        started = {
            label: children.start(
                f"identify_{label}", [*launcher, str(bag), "--band", *IDENTIFY_BAND, "--json"]
            )
            for label, bag in bags.items()
        }
        deadline = time.monotonic() + 3600.0
        # every child polled each turn (not all()'s first falsy one): each reaped as it ends
        while not all([child.poll() for child in started.values()]):
            if time.monotonic() > deadline:
                raise BenchError("identify still running after 3600 s")
            time.sleep(0.01)
        for label, child in started.items():
            done = child.wait(0.0)
            if done.returncode != 0:
                raise BenchError(f"identify ({label}) exited {done.returncode}: {child.tail()}")
            peak = re.search(rf"{PEAK_LINE} (\d+)", done.stderr)
            if peak is None:
                raise BenchError(f"identify ({label}): no '{PEAK_LINE}' line: {child.tail()}")
            peaks[label], walls[label] = int(peak.group(1)) / 1024.0, done.wall_s
    size_mb = sum(f.stat().st_size for f in bags["long"].iterdir()) / 1e6
    for bag in bags.values():
        shutil.rmtree(bag)
    return figure(
        "identify_long_bag_peak_memory_mb",
        peaks["long"],
        "MB",
        1.2,
        Check.RATIO_AT_MOST,
        baseline=peaks["short"],
        baseline_label=f"the same command on a {short_s:g} s record",
        note=f"peak RSS (wait4 ru_maxrss via vib_twin.bench.peak_rss) of vib-twin identify "
        f"--band {' '.join(IDENTIFY_BAND)} --json on a {long_s:g} s broadband cab bag "
        f"({size_mb:.0f} MB; {walls['long']:.1f} s wall) vs {short_s:g} s "
        f"({walls['short']:.1f} s wall), run side by side; flat memory: ratio <= 1.2",
    )


def calibration_figures(sizes: Sizes, work: Path) -> list[Figure]:
    return [
        coverage_figure(sizes, work),
        vs_solve_ivp_figure(sizes, work),
        calibrate_wall_figure(sizes, work),
        identify_memory_figure(sizes, work),
    ]
