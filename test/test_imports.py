"""Import structure of vib_twin (issue 14): no import cycles, function-level imports included,
and a light ``vib-twin`` start-up (the verbs that need no benchmark, numba, plotting, MCAP or
Dask code do not load it).

The graph is read from the source (every ``import`` / ``from ... import`` anywhere in a module,
relative ones resolved), not from a run, so an import inside a function that no test calls
counts too. Only imports under ``if TYPE_CHECKING:`` are left out: they never run. An edge
goes to the module named (``from a.b import c`` to ``a.b.c`` if that is a module, else to
``a.b``); the parent packages Python imports on the way are not edges, or every module in a
package whose ``__init__`` imports it would be in a cycle.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = "vib_twin"


def module_names(root: Path, package: str) -> dict[str, Path]:
    """Each module of ``package`` (a folder under ``root``) by its dotted name."""
    names = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = path
    return names


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement that can run: all but the body of ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def imported_modules(name: str, path: Path, modules: set[str]) -> set[str]:
    """The modules of ``modules`` that module ``name`` (at ``path``) imports."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in _imports(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                # `import a.b.c` binds a name for the deepest module that exists
                for depth in range(len(parts), 0, -1):
                    if ".".join(parts[:depth]) in modules:
                        found.add(".".join(parts[:depth]))
                        break
            continue
        if node.level:
            base = name.split(".")
            if not is_package:
                base = base[:-1]
            base = base[: len(base) - (node.level - 1)]
            target = ".".join([*base, node.module] if node.module else base)
        else:
            target = node.module or ""
        for alias in node.names:
            submodule = f"{target}.{alias.name}"
            if submodule in modules:
                found.add(submodule)
            elif target in modules:
                found.add(target)
    return found


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    names = module_names(root, package)
    return {name: imported_modules(name, path, set(names)) for name, path in names.items()}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component that has one (Tarjan), each as the
    modules in import order from its alphabetically first, back to it."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[set[str]] = []

    def connect(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(graph[node]):
            if succ not in index:
                connect(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1 or node in graph[node]:
                components.append(component)

    for node in sorted(graph):
        if node not in index:
            connect(node)
    return sorted(_cycle_through(min(c), c, graph) for c in components)


def _cycle_through(start: str, component: set[str], graph: dict[str, set[str]]) -> list[str]:
    """The shortest path start -> ... -> start inside the component (breadth first)."""
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for succ in sorted(graph[node] & component):
                if succ == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return [start, *reversed(path[:-1]), start] if node != start else [start] * 2
                if succ not in came_from:
                    came_from[succ] = node
                    following.append(succ)
        frontier = following
    raise AssertionError(f"{start} is in no cycle of {sorted(component)}")


def test_vib_twin_has_no_import_cycle(repo_root: Path) -> None:
    graph = import_graph(repo_root, PACKAGE)
    assert "vib_twin.bench.commands" in graph and "vib_twin.cli" in graph  # the graph is real
    assert "vib_twin.bench.arguments" in graph["vib_twin.cli"]
    cycles = import_cycles(graph)
    assert not cycles, "import cycles in vib_twin:\n" + "\n".join(" -> ".join(c) for c in cycles)


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_cycle_finder_finds_function_level_and_relative_cycles(tmp_path: Path) -> None:
    """The check can fail: a synthetic package with a cycle through an import inside a
    function, one through relative imports, a self-import, and imports that are no cycle
    (a TYPE_CHECKING-only one back, a parent package, an outside module)."""
    _write(
        tmp_path,
        {
            "pkg/__init__.py": "from pkg import a\n",
            "pkg/a.py": "import os\nimport pkg.sub.b\n",
            "pkg/sub/__init__.py": "",
            "pkg/sub/b.py": "def later() -> None:\n    from pkg import a\n",
            "pkg/sub/c.py": "from . import d\n",
            "pkg/sub/d.py": "from .. import e\n",
            "pkg/e.py": "from .sub.c import name\n",
            "pkg/f.py": "import typing\nif typing.TYPE_CHECKING:\n    from pkg import g\n"
            "else:\n    from pkg.sub import b\n",
            "pkg/g.py": "from pkg.f import thing\nfrom pkg.g import itself\n",
        },
    )
    graph = import_graph(tmp_path, "pkg")
    assert graph["pkg.f"] == {"pkg.sub.b"}  # the TYPE_CHECKING branch left out, its else kept
    assert graph["pkg.sub.d"] == {"pkg.e"}
    assert import_cycles(graph) == [
        ["pkg.a", "pkg.sub.b", "pkg.a"],
        ["pkg.e", "pkg.sub.c", "pkg.sub.d", "pkg.e"],
        ["pkg.g", "pkg.g"],
    ]


def test_a_cycle_added_to_a_copy_of_vib_twin_is_named(repo_root: Path, tmp_path: Path) -> None:
    """A lazy import of the CLI added inside a benchmark module: the cycle it closes is found."""
    copy = tmp_path / PACKAGE
    for path in module_names(repo_root, PACKAGE).values():
        target = tmp_path / path.relative_to(repo_root)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(path.read_text())
    figures = copy / "bench" / "figures.py"
    figures.write_text(figures.read_text() + "\n\ndef _parser() -> None:\n    from .. import cli\n")
    cycles = import_cycles(import_graph(tmp_path, PACKAGE))
    assert len(cycles) == 1
    cycle = cycles[0]
    assert {"vib_twin.cli", "vib_twin.bench.figures", "vib_twin.bench.arguments"} <= set(cycle)
    assert cycle[0] == cycle[-1]


# What `vib-twin --help` and `vib-twin modes` must not load (issue 14): the benchmark (but its
# options, which `vib-twin` builds its parser with), the compiler, plotting, MCAP and Dask.
HEAVY_PACKAGES = ("numba", "llvmlite", "matplotlib", "mcap", "dask", "distributed")
BENCH_OPTIONS = {"vib_twin.bench", "vib_twin.bench.arguments"}


# `vib-twin --help` builds the parser only: no model, no numerics, no ROS.
PARSER_ONLY_EXTRA = ("numpy", "scipy", "rclpy")


def is_heavy(module: str, extra: tuple[str, ...] = ()) -> bool:
    if module.startswith("vib_twin.bench"):
        return module not in BENCH_OPTIONS
    return module.split(".")[0] in (*HEAVY_PACKAGES, *extra)


# Builds the parser and runs the verb as `vib-twin` does, then lists what is loaded.
LOADED = (
    "import contextlib, io, json, sys\n"
    "from vib_twin import cli\n"
    "with contextlib.redirect_stdout(io.StringIO()):\n"
    "    try:\n"
    "        cli.main(sys.argv[1:])\n"
    "    except SystemExit as exc:\n"
    "        status = exc.code\n"
    "print(json.dumps({'status': status, 'modules': sorted(sys.modules)}))\n"
)


@pytest.mark.parametrize(
    ("argv", "extra"),
    [
        (["--help"], PARSER_ONLY_EXTRA),
        (["bench", "--help"], PARSER_ONLY_EXTRA),
        (["modes", "cab_seat"], ()),
    ],
)
def test_light_verbs_load_no_heavy_module(argv: list[str], extra: tuple[str, ...]) -> None:
    result = subprocess.run(
        [sys.executable, "-c", LOADED, *argv], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["status"] == 0
    modules: list[str] = doc["modules"]
    assert "vib_twin.cli" in modules
    heavy = [m for m in modules if is_heavy(m, extra)]
    assert heavy == [], f"vib-twin {' '.join(argv)} loads {heavy[:10]}"


def test_the_parsers_twin_names_are_the_registry() -> None:
    """`vib-twin` lists the twins from vib_twin.system_names (light); the registry holds the
    same ones, each under its own name."""
    from vib_twin import cli
    from vib_twin.systems import SYSTEMS, get_system

    assert cli.SYSTEM_NAMES == [name.value for name in SYSTEMS]
    assert all(get_system(name).name.value == name for name in cli.SYSTEM_NAMES)
