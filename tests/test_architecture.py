"""The package structure: no import cycle among tipguard's modules (imports inside
functions included), a short top level, and a supervisor that imports no simulator."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import tipguard

PACKAGE = Path(tipguard.__file__).resolve().parent
MAX_TOP_LEVEL_MODULES = 10


def _module_name(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    return ".".join(parts[:-1] if is_package else parts), is_package


def import_graph() -> dict[str, set[str]]:
    """tipguard module -> the tipguard modules it imports, from every import statement
    anywhere in the file (module level, inside functions, under TYPE_CHECKING).

    Importing ``a.b.c`` also imports the packages ``a`` and ``a.b``; those edges count
    too (except a module's own parent packages, which are imported before it)."""
    files = {(_module_name(p)): p for p in PACKAGE.rglob("*.py")}
    modules = {name: (path, pkg) for (name, pkg), path in files.items()}

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, (path, is_package) in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            found: list[str] = []
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".")[: len(name.split(".")) - node.level
                                             + (1 if is_package else 0)]
                    prefix = ".".join(base + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                found = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in modules else prefix
                         for a in node.names]
            for target in found:
                t = known(target)
                if t is None or not t.startswith("tipguard"):
                    continue
                parts = t.split(".")
                for i in range(1, len(parts) + 1):
                    pkg = ".".join(parts[:i])
                    if pkg != name and not name.startswith(pkg + "."):
                        targets.add(pkg)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_graph_sees_imports_inside_functions() -> None:
    graph = import_graph()
    assert "tipguard.physics.loads" in graph["tipguard.physics.cost"]
    assert all(name.startswith("tipguard") for deps in graph.values() for name in deps)


def test_no_import_cycle() -> None:
    assert cycles(import_graph()) == []


def test_top_level_is_short() -> None:
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top


def _imports_mujoco(code: str) -> bool:
    probe = code + "\nimport sys\nprint('mujoco' in sys.modules)\n"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True)
    return out.stdout.strip().splitlines()[-1] == "True"


def test_supervision_imports_no_simulator() -> None:
    assert not _imports_mujoco("import tipguard.supervision.supervisor, "
                               "tipguard.supervision.robust, tipguard.control.presets")


def test_supervisor_from_preset_with_data_imports_no_simulator() -> None:
    code = """
from tipguard.control.testing import PointMassArm, make_observation
from tipguard.observation import Command
from tipguard.physics.machine import Machine
from tipguard.supervision.supervisor import Supervisor
sup = Supervisor.from_preset("tof_mpc", Machine.table1(), PointMassArm())
decision = sup.step(make_observation(0.0, arm_q=[0, 0.3, -0.5, 0.0]),
                    Command([0.2, 0, 0], [0, 0, 0, 0]))
assert decision.fault is None, decision.fault
"""
    assert not _imports_mujoco(code)


def test_the_probe_sees_mujoco() -> None:
    assert _imports_mujoco("import tipguard.models")
