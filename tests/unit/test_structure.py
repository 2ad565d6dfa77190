"""The code's shape, read from the AST: parts, not mixins; no part reading another's private state; short functions;
no import circle among the project's modules.

- No class in ``autopilot/`` has more than one first-party base class (a mixin stack is one class split in files).
- No code in ``autopilot/`` reads or writes another object's private attribute: ``x._name`` is allowed only on
  ``self`` or ``cls`` (and NamedTuple's own ``_replace``/``_fields``/``_asdict``/``_make``). A part that needs another's
  state gets it as an argument or a returned record.
- No function in ``autopilot/`` or ``sim_bridge/`` is longer than 60 lines; argparse parser builders (a function
  whose name ends in ``parser``) are the one kind allowed, as one declaration per option reads best as a list.
- The first-party modules (``autopilot``, ``sim_bridge``, ``gcs_scripts``) import one another without a circle,
  function-level imports included (a circle hidden in a function is still a circle).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.unit.test_architecture import FIRST_PARTY, ROOT, imports_of, module_name

pytestmark = pytest.mark.unit

MAX_FUNCTION_LINES = 60
NAMEDTUPLE_API = {"_replace", "_fields", "_asdict", "_make", "_field_defaults"}


def _trees(root: Path, tops: tuple[str, ...]):
    for top in tops:
        for path in sorted((root / top).rglob("*.py")):
            yield path, ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _first_party_names(tree: ast.Module) -> set[str]:
    """Names bound in the module to first-party classes: its own classes and what it imports from the project."""
    names = {n.name for n in tree.body if isinstance(n, ast.ClassDef)}
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and (n.level or (n.module or "").startswith(FIRST_PARTY)):
            names |= {a.asname or a.name for a in n.names}
    return names


def mixin_classes(root: Path = ROOT) -> list[str]:
    found = []
    for path, tree in _trees(root, ("autopilot",)):
        own = _first_party_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                bases = [b.id for b in node.bases if isinstance(b, ast.Name) and b.id in own]
                bases += [ast.unparse(b) for b in node.bases if isinstance(b, ast.Attribute)]
                if len(bases) > 1:
                    found.append(f"{path.relative_to(root)}:{node.lineno} {node.name}({', '.join(bases)})")
    return found


def private_reads(root: Path = ROOT) -> list[str]:
    found = []
    for path, tree in _trees(root, ("autopilot",)):
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")):
                continue
            if node.attr in NAMEDTUPLE_API:
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            found.append(f"{path.relative_to(root)}:{node.lineno} {ast.unparse(node)}")
    return found


def long_functions(root: Path = ROOT) -> list[str]:
    found = []
    for path, tree in _trees(root, ("autopilot", "sim_bridge")):
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not node.name.endswith("parser"):
                n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                if n > MAX_FUNCTION_LINES:
                    found.append(f"{path.relative_to(root)}:{node.lineno} {node.name}() {n} lines")
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the first-party modules it imports (a name imported from a package counts as the package's
    submodule when one exists, else the package)."""
    modules = {module_name(p, root): p for top in FIRST_PARTY for p in (root / top).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        deps = set()
        for _line, target in imports_of(path, module):
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != module and not module.startswith(target + "."):
                deps.add(target)  # a package's __init__ imported by its own submodule is not a circle of code
        graph[module] = deps
    return graph


def import_circles(root: Path = ROOT) -> list[str]:
    """Each strongly connected set of two or more modules (Tarjan), as 'a -> b -> a'."""
    graph = import_graph(root)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[str] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(" <-> ".join(sorted(comp)))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_class_has_more_than_one_first_party_base():
    assert mixin_classes() == []


def test_no_code_reads_another_objects_private_attributes():
    assert private_reads() == []


def test_no_function_is_longer_than_60_lines():
    assert long_functions() == []


def test_the_project_has_no_import_circle():
    assert import_circles() == []


def test_each_check_finds_what_it_is_for(tmp_path):
    """Each kind of breach, planted in a copy of the layout, is reported (so the tests above can fail)."""
    for pkg in ("autopilot/core", "sim_bridge", "gcs_scripts"):
        (tmp_path / pkg).mkdir(parents=True)
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "autopilot/__init__.py").write_text("")
    (tmp_path / "autopilot/core/a.py").write_text(
        "from .b import B, C\n\nclass A(B, C):\n    def f(self, other):\n        return other._x + self._y\n"
    )
    (tmp_path / "autopilot/core/b.py").write_text("from . import a\n\nclass B: ...\nclass C: ...\n")
    body = "".join(f"    x{i} = {i}\n" for i in range(60))
    (tmp_path / "sim_bridge/long.py").write_text(f"def long():\n{body}\n\ndef build_parser():\n{body}\n")
    assert mixin_classes(tmp_path) == ["autopilot/core/a.py:3 A(B, C)"]
    assert private_reads(tmp_path) == ["autopilot/core/a.py:5 other._x"]
    assert long_functions(tmp_path) == ["sim_bridge/long.py:1 long() 61 lines"]
    assert import_circles(tmp_path) == ["autopilot.core.a <-> autopilot.core.b"]
