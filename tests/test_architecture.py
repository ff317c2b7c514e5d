"""The package's shape: no import cycles, no reaching into other modules' private names.

The layer order itself is the import-linter contract in pyproject.toml (`lint-imports`,
run by the test command); these checks cover what a layers contract cannot see: cycles
between modules of one layer, and private names used across modules."""

import ast
import importlib
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "armesh"
# The experiment scripts are armesh's users too: what they need must be public.
SCRIPTS = sorted((ROOT / "experiments").glob("*.py"))


def strongly_connected(graph: dict) -> list[list[str]]:
    """Tarjan's algorithm: the components with more than one module (or a self-import)."""
    index, low, stack, on_stack, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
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
            if len(component) > 1 or v in graph[v]:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_strongly_connected_finds_a_cycle():
    assert strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert strongly_connected({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    """Every import counts, also those inside functions (grimp sees them all)."""
    g = grimp.build_graph("armesh")
    graph = {m: {d for d in g.find_modules_directly_imported_by(m) if d.startswith("armesh")}
             for m in g.modules if m.startswith("armesh")}
    assert strongly_connected(graph) == []


def private_uses(path: Path) -> list[str]:
    """`from armesh.x import _name`, and `obj._name` on anything but self / cls."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("armesh"):
            found += [f"{node.lineno}: from {node.module} import {a.name}" for a in node.names
                      if a.name.startswith("_") and not a.name.startswith("__")]
        elif (isinstance(node, ast.Attribute) and node.attr.startswith("_")
              and not node.attr.startswith("__")
              and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
            found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_private_use_is_detected(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("from armesh.geometry.io import _read_obj\nx = grammar._tri_labels\n"
                     "y = self._ok\n")
    assert private_uses(probe) == ["1: from armesh.geometry.io import _read_obj",
                                   "2: grammar._tri_labels"]


@pytest.mark.parametrize("path", sorted(SRC.rglob("*.py")) + SCRIPTS,
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_names_across_modules(path):
    assert private_uses(path) == []



def exception_classes() -> dict[str, type]:
    """Every class defined in armesh that derives from an exception, by qualified name."""
    found = {}
    for path in sorted(SRC.rglob("*.py")):
        names = [n.name for n in ast.walk(ast.parse(path.read_text()))
                 if isinstance(n, ast.ClassDef)]
        if names:
            module = ".".join(("armesh", *path.relative_to(SRC).with_suffix("").parts))
            loaded = importlib.import_module(module)
            found |= {f"{module}.{name}": getattr(loaded, name) for name in names
                      if isinstance(getattr(loaded, name, None), type)
                      and issubclass(getattr(loaded, name), BaseException)}
    return found


def test_every_armesh_error_is_an_input_error():
    """One name catches every bad input (the scripts' `run_script`, `armesh.train`), so a
    new error class must derive from it, or the scripts would print its traceback."""
    import armesh
    from armesh.errors import InputError

    errors = exception_classes()
    assert "armesh.geometry.io.MeshError" in errors and len(errors) >= 12
    assert [name for name, cls in errors.items() if not issubclass(cls, InputError)] == []
    assert armesh.InputError is InputError and issubclass(InputError, ValueError)
