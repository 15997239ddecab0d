"""Design sweeps on a process pool and on a Dask cluster give the serial sweep's numbers."""

from __future__ import annotations

import json

import pytest
from test_cli import vib_twin

from vib_twin.errors import ConfigError
from vib_twin.sweep import run_sweep
from vib_twin.systems import get_system, load_values

ARGS = ["sweep", "cab_seat", "--param", "mount_stiffness", "--values", "1e6", "2e6", "4e6",
        "--set", "duration=4", "--set", "rate_hz=400", "--json"]  # fmt: skip


@pytest.mark.parametrize("backend", ["process", "dask"])
def test_parallel_backends_reproduce_the_serial_sweep(backend: str) -> None:
    serial = json.loads(vib_twin(*ARGS, "--backend", "serial").stdout)
    parallel = json.loads(vib_twin(*ARGS, "--backend", backend, "--jobs", "2").stdout)
    assert parallel["points"] == serial["points"]  # same runs, bit for bit, in order
    assert [p["value"] for p in serial["points"]] == [1e6, 2e6, 4e6]
    # and the physics still holds: on the bump road the seat power falls with stiffness
    seat = [p["seat_z_total_power"] for p in serial["points"]]
    assert seat[0] > seat[1] > seat[2]


def test_bad_sweep_requests_fail_before_any_worker_starts() -> None:
    values = load_values(get_system("cab_seat"), None, {})
    with pytest.raises(ConfigError, match="cannot be swept for cab_seat; valid: mount_stiffness"):
        run_sweep("cab_seat", values, "mount_stifness", [1e6])
    with pytest.raises(ConfigError, match="--jobs 0"):
        run_sweep("cab_seat", values, "mount_stiffness", [1e6], jobs=0)
    with pytest.raises(ConfigError, match="--scheduler is for --backend dask"):
        run_sweep("cab_seat", values, "mount_stiffness", [1e6], scheduler="tcp://x:1")
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler"):
        run_sweep("cab_seat", values, "mount_stiffness", [1e6], "dask", 1, "tcp://127.0.0.1:9")
    bad = vib_twin(*ARGS[:5], "-5", "--backend", "process", check=False)
    assert bad.returncode == 2 and "mount_stiffness" in bad.stderr
    assert ">= 100 and <= 1e+09 N/m" in bad.stderr


@pytest.mark.parametrize(
    ("system", "scenario", "parameter", "bad"),
    [
        ("cab_seat", "bumps_both_sides_4p4kmh", "mount_stiffness", 1e12),
        ("isolation_table", "lcd_inspection_diagonal", "stage_acceleration", 1e9),
    ],
)
def test_every_point_is_checked_before_any_runs(
    system: str, scenario: str, parameter: str, bad: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bad last point is refused naming it, with no point run (no backend called)."""
    import vib_twin.sweep as sweep

    def never(*args: object) -> None:
        raise AssertionError("a point ran before every point was checked")

    monkeypatch.setattr(sweep, "SWEEP_BACKENDS", dict.fromkeys(sweep.SWEEP_BACKENDS, never))
    values = load_values(get_system(system), None, {"scenario": scenario})
    with pytest.raises(ConfigError, match=rf"^--values: {parameter} = {bad!r} is invalid"):
        run_sweep(system, values, parameter, [1.0 if "acc" in parameter else 2e6, bad], "serial")
