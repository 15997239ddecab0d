"""The package builds with colcon into the layout ``ros2 run vib_twin <exe>`` uses: colcon's
default isolated layout, ``install/vib_twin/...``, as the README says."""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE_FILES = [
    "package.xml",
    "setup.py",
    "setup.cfg",
    "resource",
    "vib_twin",
    "config",
    "launch",
    "msg_examples",
]


def node_names(repo_root: Path) -> list[str]:
    """The executables setup.py declares (read from its NODES mapping)."""
    tree = ast.parse((repo_root / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return list(ast.literal_eval(node.value))
    raise AssertionError("setup.py has no NODES mapping")


@pytest.fixture(scope="module")
def install_dir(tmp_path_factory: pytest.TempPathFactory, repo_root: Path) -> Path:
    """The package's install prefix, ``install/vib_twin``, of a ``colcon build``."""
    if shutil.which("colcon", path=str(Path(sys.executable).parent)) is None:
        pytest.fail("colcon is not installed (requirements-dev.txt installs it)")
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / "vib_twin"
    src.mkdir(parents=True)
    for name in PACKAGE_FILES:
        path = repo_root / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, src / name)
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    result = subprocess.run(
        ["colcon", "build", "--base-paths", "src"],
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return ws / "install" / "vib_twin"


def test_ament_index_registers_vib_twin(install_dir: Path) -> None:
    marker = install_dir / "share" / "ament_index" / "resource_index" / "packages" / "vib_twin"
    assert marker.is_file()
    assert (install_dir / "share" / "vib_twin" / "package.xml").is_file()
    assert (install_dir / "share" / "vib_twin" / "config" / "cab_seat.yaml").is_file()
    assert (install_dir / "share" / "vib_twin" / "launch" / "cab_seat.sh").is_file()


def test_every_node_is_in_lib_vib_twin(install_dir: Path, repo_root: Path) -> None:
    names = node_names(repo_root)
    assert {"cab_seat_sim", "bag_recorder"} <= set(names)
    for name in names:
        exe = install_dir / "lib" / "vib_twin" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe


def test_installed_command_runs_from_the_install_tree(install_dir: Path, tmp_path: Path) -> None:
    # What `source install/setup.bash` provides, outside the source tree.
    env = dict(os.environ)
    site = install_dir / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    env["PYTHONPATH"] = str(site / "site-packages")
    env["AMENT_PREFIX_PATH"] = f"{install_dir}{os.pathsep}{env.get('AMENT_PREFIX_PATH', '')}"
    env.pop("VIB_TWIN_CONFIG_DIR", None)
    # The benchmark too (vib-twin's bench verb runs it): it is installed inside vib_twin, and
    # no top-level package `bench` is.
    where = subprocess.run(
        [
            sys.executable,
            "-c",
            "import importlib.util, vib_twin.bench, vib_twin.config as c; "
            "print(c.__file__, c.config_dir(), vib_twin.bench.__file__, "
            "importlib.util.find_spec('bench'))",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert where[0].startswith(str(install_dir)), where
    assert where[1] == str(install_dir / "share" / "vib_twin" / "config")
    assert where[2].startswith(str(install_dir)), where
    assert where[3] == "None", where
    result = subprocess.run(
        [str(install_dir / "lib" / "vib_twin" / "vib-twin"), "modes", "cab_seat", "--json"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    modes = json.loads(result.stdout)["modes"]
    assert [round(m["frequency_hz"], 1) for m in modes] == [4.3, 17.4, 22.6, 36.1]
