"""`pip install` as a user installs: the checkout, non-editable, into a fresh virtual environment
from the runtime requirements alone (requirements.txt, none of the dev requirements), gives a
working ``vib-twin`` and every node. No ROS 2 graph is started (no DDS), so this runs in the
suite's first pass.

Also, without installing anything: every third-party module vib_twin imports (its benchmark,
vib_twin/bench, included; at module level or inside a function) comes from a package setup.py
declares, and requirements.txt pins the same packages.
"""

from __future__ import annotations

import ast
import importlib.metadata as metadata
import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import vib_twin
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from test_colcon_install import node_names

# Only the dev requirements bring these: none may be in the fresh environment.
DEV_ONLY = (
    "pytest",
    "pytest-xdist",
    "mcap-ros2-support",
    "hypothesis",
    "ruff",
    "mypy",
    "colcon-common-extensions",
)
# What a clone has that the package does not: the repo's own venv, runs, build trees, caches.
NOT_SOURCE = shutil.ignore_patterns(
    ".git",
    ".venv",
    "bags",
    "build",
    "install",
    "log",
    "test-artifacts",
    "__pycache__",
    "*.egg-info",
    ".*_cache",
)
FIRST_PARTY = {"vib_twin", "test"}
# Standard library from Python 3.14 on; before it the code imports backports.zstd instead.
LATER_STDLIB = {"compression"}
DURATION_S = 2.0
SAMPLE_RATE_HZ = 1000.0  # config/cab_seat.yaml's output rate


def runtime_requirements(repo_root: Path) -> list[Requirement]:
    """setup.py's RUNTIME_REQUIREMENTS (its install_requires)."""
    tree = ast.parse((repo_root / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == (
            "RUNTIME_REQUIREMENTS"
        ):
            return [Requirement(text) for text in ast.literal_eval(node.value)]
    raise AssertionError("setup.py has no RUNTIME_REQUIREMENTS list")


def pinned_requirements(repo_root: Path) -> list[Requirement]:
    lines = (repo_root / "requirements.txt").read_text().splitlines()
    return [Requirement(line) for line in lines if line.strip() and not line.startswith(("#", "-"))]


def imported_modules(repo_root: Path) -> dict[str, str]:
    """Each third-party top-level module imported under vib_twin/, with one place."""
    found: dict[str, str] = {}
    for path in sorted((repo_root / "vib_twin").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in FIRST_PARTY:
                    found.setdefault(top, f"{path.relative_to(repo_root)}:{node.lineno}")
    return found


def installed_closure(requirements: list[Requirement]) -> set[str]:
    """The distributions these requirements bring, transitively, as installed in this venv."""
    seen: set[str] = set()
    todo = list(requirements)
    while todo:
        requirement = todo.pop()
        if requirement.marker is not None and not requirement.marker.evaluate({"extra": ""}):
            continue
        key = canonicalize_name(requirement.name)
        if key in seen:
            continue
        seen.add(key)
        extras = {"", *requirement.extras}
        for text in metadata.requires(requirement.name) or []:
            dep = Requirement(text)
            if dep.marker is None or any(dep.marker.evaluate({"extra": e}) for e in extras):
                dep.marker = None
                todo.append(dep)
    return seen


def test_every_imported_package_is_a_declared_runtime_requirement(repo_root: Path) -> None:
    modules = imported_modules(repo_root)
    # The case: bag info, reindex and the bench import mcap.
    assert {"mcap", "rclpy", "rosbags", "pyarrow", "distributed", "diagnostic_msgs"} <= set(modules)
    closure = installed_closure(runtime_requirements(repo_root))
    providers = metadata.packages_distributions()
    for module, where in sorted(modules.items()):
        if module in LATER_STDLIB:
            continue
        dists = {canonicalize_name(d) for d in providers.get(module, [])}
        assert dists, f"{module} (imported at {where}) is not installed in this venv"
        assert dists & closure, (
            f"{module} (imported at {where}) comes from {sorted(dists)}, which setup.py's "
            "RUNTIME_REQUIREMENTS do not bring"
        )


def test_requirements_txt_pins_what_setup_py_declares(repo_root: Path) -> None:
    declared = {canonicalize_name(r.name) for r in runtime_requirements(repo_root)}
    pinned = pinned_requirements(repo_root)
    assert {canonicalize_name(r.name) for r in pinned} == declared
    for requirement in pinned:
        assert [s.operator for s in requirement.specifier] == ["=="], requirement
    dev = (repo_root / "requirements-dev.txt").read_text()
    assert "-r requirements.txt" in dev.splitlines()
    # mcap is runtime now; the dev file must not pin it a second time
    assert not re.search(r"^mcap[=<>~ ]", dev, re.MULTILINE)


@pytest.fixture(scope="module")
def fresh_venv(tmp_path_factory: pytest.TempPathFactory, repo_root: Path) -> Iterator[Path]:
    root = tmp_path_factory.mktemp("install")
    # A copy, so that building the package leaves no build/ or *.egg-info in the checkout.
    source = root / "source"
    shutil.copytree(repo_root, source, ignore=NOT_SOURCE)
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    uv = Path(sys.executable).parent / "uv"  # scripts/setup.sh's, where it installed with uv
    if uv.exists():
        # The pinned runtime requirements first, by uv (seconds, not pip's minute of
        # downloads and compiling; Python compiles what it imports, as for any user); the
        # user's pip command below then resolves them again, finds them satisfied, and
        # builds and installs the checkout.
        subprocess.run(
            [str(uv), "pip", "install", "--quiet", "--python",
             str(venv / "bin" / "python"), "-r", str(source / "requirements.txt")],
            cwd=root, env=fresh_env(venv), check=True, timeout=600,
        )  # fmt: skip
    result = subprocess.run(
        [
            str(venv / "bin" / "python"),
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
            str(source / "requirements.txt"),
            str(source),
        ],
        cwd=root,
        env=fresh_env(venv),
        capture_output=True,
        text=True,
        timeout=3600,
    )
    assert result.returncode == 0, "pip install failed:\n" + (result.stdout + result.stderr)[-6000:]
    yield venv


def fresh_env(venv: Path) -> dict[str, str]:
    """The environment of a user of ``venv`` alone: this suite's venv off PATH, no overrides."""
    skip = {"VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "VIB_TWIN_CONFIG_DIR", "AMENT_PREFIX_PATH",
            "PYTHONDONTWRITEBYTECODE"}  # fmt: skip
    env = {key: value for key, value in os.environ.items() if key not in skip}
    ours = str(Path(sys.executable).parent)
    path = [p for p in env.get("PATH", "").split(os.pathsep) if p and p != ours]
    env["PATH"] = os.pathsep.join([str(venv / "bin"), *path])
    env["VIRTUAL_ENV"] = str(venv)
    return env


def run(venv: Path, cwd: Path, *command: str) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(
        [str(venv / "bin" / command[0]), *command[1:]],
        cwd=cwd,
        env=fresh_env(venv),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, f"{' '.join(command)}: {result.stderr}"
    return result


def test_only_runtime_packages_are_installed(fresh_venv: Path, tmp_path: Path) -> None:
    listed = run(fresh_venv, tmp_path, "python", "-m", "pip", "list", "--format=json").stdout
    installed = {canonicalize_name(entry["name"]) for entry in json.loads(listed)}
    assert {"vib-twin", "mcap", "rosbags", "pyarrow", "distributed"} <= installed
    assert installed.isdisjoint(canonicalize_name(name) for name in DEV_ONLY), sorted(
        installed & {canonicalize_name(name) for name in DEV_ONLY}
    )
    # Installed, not linked to the checkout: the code and the config are the venv's own.
    where = run(
        fresh_venv,
        tmp_path,
        "python",
        "-c",
        "import importlib.util, vib_twin, vib_twin.bench, vib_twin.config as c; "
        "print(vib_twin.__file__, vib_twin.bench.__file__, c.config_dir(), "
        "importlib.util.find_spec('bench'))",
    ).stdout.split()
    assert all(Path(p).is_relative_to(fresh_venv) for p in where[:3]), where
    assert Path(where[2]) == fresh_venv / "share" / "vib_twin" / "config"
    assert where[3] == "None"  # the benchmark is vib_twin.bench, no top-level package of its own


def test_every_node_is_installed_and_answers_help(
    fresh_venv: Path, repo_root: Path, tmp_path: Path
) -> None:
    for name in [*node_names(repo_root), "vib-twin"]:
        exe = fresh_venv / "bin" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    # a twin node's help comes from its schema and topic list, and starts nothing
    usage = run(fresh_venv, tmp_path, "cab_seat_sim", "--help").stdout
    assert usage.startswith("usage: cab_seat_sim")
    assert "seat_mass = " in usage and "/seat/imu [sensor_msgs/msg/Imu]" in usage
    usage = run(fresh_venv, tmp_path, "bag_recorder", "--help").stdout
    assert usage.startswith("usage: bag_recorder")
    assert "--output" in usage and "--max-cache-size" in usage


def test_modes_simulate_bag_info_and_analyze(fresh_venv: Path, tmp_path: Path) -> None:
    modes = json.loads(run(fresh_venv, tmp_path, "vib-twin", "modes", "cab_seat", "--json").stdout)
    # The cab and seat model's four modes (the same as test_colcon_install's installed run)
    assert [round(m["frequency_hz"], 1) for m in modes["modes"]] == [4.3, 17.4, 22.6, 36.1]

    bag = tmp_path / "broadband"
    wrote = run(
        fresh_venv,
        tmp_path,
        "vib-twin",
        "simulate",
        "cab_seat",
        "--scenario",
        "broadband_mounts",
        "--duration",
        str(DURATION_S),
        "--out",
        str(bag),
    ).stdout
    written = re.search(r"\((\d+) messages\)", wrote)
    assert written, wrote
    total = int(written.group(1))

    info = run(fresh_venv, tmp_path, "vib-twin", "bag", "info", str(bag)).stdout
    counts = {
        topic: int(count)
        for topic, count in re.findall(r"^\s+(/\S+)\s+\S+\s+count\s+(\d+)", info, re.MULTILINE)
    }
    samples = round(DURATION_S * SAMPLE_RATE_HZ) + 1  # both ends of the run
    for topic in ("/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"):
        assert counts[topic] == samples, (topic, counts)
    assert sum(counts.values()) == total
    assert re.search(rf"^Messages:\s+{total}$", info, re.MULTILINE), info

    analysis = json.loads(
        run(fresh_venv, tmp_path, "vib-twin", "analyze", str(bag), "--json").stdout
    )
    seat = analysis["topics"]["/seat/imu"]
    assert seat["samples"] == samples
    assert seat["linear_acceleration"]["z"]["rms"] > 0  # the mounts shake the seat
    # The same wheels and the same bag: the installed package computes what the checkout does.
    assert analysis == json.loads(vib_twin("analyze", str(bag), "--json").stdout)
