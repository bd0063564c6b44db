"""The plan of the house, as tests: imports run one way, no cycles, spec/ is pure data, nothing
is told apart by ``hasattr``, and every spec validates against the published JSON Schema."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from casplan import data
from casplan.spec import load_spec
from casplan.spec.schema import json_schema

from .conftest import ROOT, SPECS

PACKAGE = ROOT / "casplan"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _owner(name: str) -> str | None:
    """The casplan module a dotted import name refers to (longest existing prefix)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _resolve(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def imports_of(module: str) -> set[str]:
    """Every casplan module ``module`` imports: at module level, in functions, and for type
    checking alike (a cycle of type-only imports is still a knot in the plan)."""
    path = MODULES[module]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node, module, path.name == "__init__.py")
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                     for a in node.names]
        else:
            continue
        for name in names:
            owner = _owner(name) if name.startswith("casplan") else None
            if owner is not None and owner != module:
                out.add(owner)
    return out


GRAPH = {m: imports_of(m) for m in MODULES}


def _cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in GRAPH:
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles():
    """No two casplan modules import each other, directly or around a loop."""
    assert _cycles() == []


def test_the_lower_layers_know_nothing_of_the_upper():
    """sqp/ and qp/ see a problem through a narrow interface: no robots, terms, collision,
    problems or viewer; spec/ is pure data."""
    allowed = {
        "casplan.sqp": ("casplan.sqp", "casplan.qp", "casplan.errors", "casplan.status"),
        "casplan.qp": ("casplan.qp", "casplan.errors"),
        "casplan.spec": ("casplan.spec", "casplan.errors", "casplan.qp", "casplan.sqp",
                         "casplan.status", "casplan.data"),
    }
    for layer, ok in allowed.items():
        for module, used in GRAPH.items():
            if module == layer or module.startswith(layer + "."):
                wrong = sorted(u for u in used if u != "casplan" and not u.startswith(ok))
                assert not wrong, f"{module} imports {wrong}"


def test_import_casplan_spec_loads_no_casadi():
    code = ("import sys, casplan.spec; "
            "print('casadi' in sys.modules, 'fcl' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.split() == ["False", "False"]


def test_nothing_is_told_apart_by_hasattr():
    """Interfaces are declared (Protocols and enums), not sniffed."""
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and isinstance(n.func, ast.Name) and n.func.id == "hasattr"]
        assert not calls, f"{module} line {calls[0].lineno} uses hasattr"


SPEC_FILES = sorted(p for folder in (SPECS, data.data_path("humanoid")) for p in folder.rglob("*")
                    if p.suffix in (".yaml", ".yml", ".json")
                    and "scenes" not in p.parts and "walks" not in p.parts)
"""Problem specs (scene files and walk files have formats of their own; test_humanoid runs the
walks)."""


@pytest.mark.parametrize("path", SPEC_FILES, ids=lambda p: p.name)
def test_every_spec_validates_against_the_schema(path):
    """``casplan schema`` and the loader agree: every shipped spec passes both."""
    spec = load_spec(path)
    jsonschema.validate(spec.to_dict(), json_schema())
    raw = json.loads(path.read_text()) if path.suffix == ".json" else None
    if raw is not None:
        jsonschema.validate(raw, json_schema())


def test_the_schema_rejects_what_the_loader_rejects():
    bad = {"basic_info": {"n_steps": 3, "manip": "rightarm"}, "init_info": {"type": "stationary"},
           "costs": [{"type": "joint_vel", "params": {"coefs": [1]}}]}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, json_schema())
    with pytest.raises(Exception, match="coefs"):
        load_spec(bad)
