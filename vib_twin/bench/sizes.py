"""Problem sizes of a benchmark run: full, --quick (< 3 min on 2 cores) and --tiny (tests)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum


class Level(StrEnum):
    FULL = "full"
    QUICK = "quick"
    TINY = "tiny"


@dataclass(frozen=True)
class Sizes:
    level: Level
    repeats: int  # offline timings: best of this many
    cab_window_s: float  # solve_ivp comparison window of the cab (from the first bump)
    table_window_s: float  # the same for the table, from the start of the move
    cab_duration_s: float  # 0 = the whole scenario (16.5 s)
    table_duration_s: float  # 0 = the whole scenario (13.4 s)
    yaw_duration_s: float
    free_duration_s: float
    simulate_duration_s: float  # 0 = the whole scenario
    recorder_duration_s: float  # recorder load: duration x 30,000 pre-serialized cab messages
    lockstep_duration_s: float
    pingpong_round_trips: int
    lockstep_rounds: int  # lockstep and ping-pong runs, alternated: the best of each
    recorder_ladder_runs: int  # runs per subscriber at most (the offered rate stepped down)
    analyze_duration_s: float  # simulated seconds in the analysed cab bag
    sweep_points: int  # points of the mount-stiffness sweep (geometric over 0.5-8 MN/m)
    sweep_duration_s: float  # simulated seconds per point
    sweep_rounds: int  # serial and pool timings, interleaved: the best of each
    live_jitter_duration_s: float  # each 1 kHz sim node at real-time factor 1, recorded
    calibrate_coverage_seeds: int  # noisy cab bags fitted for the intervals' coverage
    calibrate_coverage_s: float  # seconds of each (1 kHz broadband mount motion)
    calibrate_ivp_fit_s: float  # record of the fit beside least_squares on solve_ivp
    calibrate_wall_record_s: float  # record of the timed `vib-twin calibrate` (issue: 30 s)
    identify_long_s: float  # the long record of identify's memory
    identify_short_s: float  # beside it: past the imports' and sums' fixed growth (~60 s)


FULL = Sizes(
    level=Level.FULL,
    repeats=3,
    cab_window_s=14.0,
    table_window_s=13.4,
    cab_duration_s=0.0,
    table_duration_s=0.0,
    yaw_duration_s=0.5,
    free_duration_s=0.1,
    simulate_duration_s=0.0,
    recorder_duration_s=20.0,
    lockstep_duration_s=4.0,
    pingpong_round_trips=40_000,
    lockstep_rounds=2,
    recorder_ladder_runs=3,
    analyze_duration_s=830.0,  # a 1 GB bag (1.15 MB per simulated second)
    sweep_points=32,
    sweep_duration_s=40.0,
    sweep_rounds=3,
    live_jitter_duration_s=60.0,
    calibrate_coverage_seeds=50,
    calibrate_coverage_s=5.0,
    calibrate_ivp_fit_s=2.0,
    calibrate_wall_record_s=30.0,
    identify_long_s=600.0,
    identify_short_s=60.0,
)
QUICK = replace(
    FULL,
    level=Level.QUICK,
    cab_window_s=2.0,
    table_window_s=2.0,
    yaw_duration_s=0.05,
    free_duration_s=0.02,
    recorder_duration_s=5.0,
    lockstep_duration_s=0.5,
    pingpong_round_trips=5_000,
    lockstep_rounds=3,
    analyze_duration_s=20.0,
    sweep_points=32,
    sweep_duration_s=20.0,
    live_jitter_duration_s=10.0,
    calibrate_coverage_seeds=10,
    calibrate_coverage_s=3.0,
    calibrate_ivp_fit_s=1.0,
    calibrate_wall_record_s=10.0,
    identify_long_s=120.0,
)
TINY = replace(
    QUICK,
    level=Level.TINY,
    repeats=1,
    cab_window_s=0.2,
    table_window_s=0.2,
    cab_duration_s=3.0,
    table_duration_s=1.0,
    yaw_duration_s=0.005,
    free_duration_s=0.002,
    simulate_duration_s=1.0,
    recorder_duration_s=0.5,
    lockstep_duration_s=0.1,
    pingpong_round_trips=1000,
    lockstep_rounds=1,
    recorder_ladder_runs=1,
    analyze_duration_s=1.0,
    sweep_points=2,
    sweep_duration_s=1.0,
    sweep_rounds=1,
    live_jitter_duration_s=1.0,
    calibrate_coverage_seeds=3,
    calibrate_coverage_s=1.0,
    calibrate_ivp_fit_s=0.1,
    calibrate_wall_record_s=1.0,
    identify_long_s=30.0,
    identify_short_s=3.0,
)


def sizes_for(quick: bool, tiny: bool, analyze_duration_s: float | None) -> Sizes:
    chosen = TINY if tiny else QUICK if quick else FULL
    if analyze_duration_s is not None:
        chosen = replace(chosen, analyze_duration_s=analyze_duration_s)
    return chosen
