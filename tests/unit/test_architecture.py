"""The dependency table of the architecture page (docs/architecture.md, its one copy), enforced on every module's
imports (read from its AST). The rules below are compared with that table, so the page and the rules cannot drift.

The standard library is allowed everywhere but where a row says otherwise; the page lists the exceptions and why.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
STDLIB = set(sys.stdlib_module_names) | {"__future__"}

# package prefix -> (allowed first-party prefixes, allowed third-party top-level names, forbidden stdlib names)
RULES: dict[str, tuple[tuple[str, ...], set[str], set[str]]] = {
    "autopilot.core": (("autopilot.core",), {"numpy", "scipy"}, set()),
    "autopilot.wire": (
        ("autopilot.core", "autopilot.wire"),
        {"pymavlink", "fastcrc"},
        {"socket", "selectors", "threading"},
    ),
    "autopilot.shell": (("autopilot.core", "autopilot.wire", "autopilot.shell", "autopilot"), {"numpy"}, set()),
    "autopilot": (("autopilot",), set(), set()),  # autopilot/__init__.py, __main__.py
    "sim_bridge": (
        ("autopilot.core", "autopilot.wire", "sim_bridge"),
        {"numpy", "scipy", "pymavlink", "matplotlib", "dask", "distributed", "pandas", "pyarrow", "tqdm"},
        set(),
    ),
    "gcs_scripts": (("gcs_scripts",), {"pymavlink", "numpy", "matplotlib"}, set()),
}
EXCEPTIONS = {
    ("sim_bridge.sitl.pytest_plugin", "gcs_scripts.client"),
    ("sim_bridge.sitl.pytest_plugin", "pytest"),
    ("sim_bridge.sweep.mission_plan", "gcs_scripts.mission_files"),
    ("sim_bridge.sweep.sitl_flight", "gcs_scripts.tlogframes"),
    ("sim_bridge.tools.bench.lockstep", "gcs_scripts.tlogframes"),
    ("sim_bridge", "autopilot"),
    ("sim_bridge.tools.bench.report", "autopilot"),
    ("sim_bridge.sitl.zygote_server", "setproctitle"),  # a forked process's title (ps shows what runs)
}
COMPOSITION_ROOT = "autopilot.shell.vehicle"
MAY_IMPORT_ROOT = {"autopilot.shell.cli"}
FIRST_PARTY = ("autopilot", "sim_bridge", "gcs_scripts")
ARCHITECTURE_PAGE = ROOT / "docs" / "architecture.md"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module is None or node.level and not node.module:
                out += [(node.lineno, f"{target}.{alias.name}") for alias in node.names]
            else:
                # "from pkg import name" may name a submodule: keep the most specific that is first-party
                out += [(node.lineno, target)]
                if target.startswith(FIRST_PARTY):
                    out += [(node.lineno, f"{target}.{alias.name}") for alias in node.names]
    return out


def rule_for(module: str) -> tuple[str, tuple[tuple[str, ...], set[str], set[str]]]:
    for prefix in sorted(RULES, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return prefix, RULES[prefix]
    raise AssertionError(f"{module}: no rule in the dependency table")


def violations(root: Path = ROOT) -> list[str]:
    found = []
    for top in FIRST_PARTY:
        for path in sorted((root / top).rglob("*.py")):
            module = module_name(path, root)
            prefix, (first_party, third_party, no_stdlib) = rule_for(module)
            for line, target in imports_of(path, module):
                where = f"{path.relative_to(root)}:{line}: {module} imports {target}"
                head = target.split(".")[0]
                if any(module == m and (target == t or target.startswith(t + ".")) for m, t in EXCEPTIONS):
                    continue
                if target == COMPOSITION_ROOT or target.startswith(COMPOSITION_ROOT + "."):
                    if module not in MAY_IMPORT_ROOT and module != COMPOSITION_ROOT:
                        found.append(f"{where} (only the CLI imports the composition root)")
                    continue
                if head in FIRST_PARTY:
                    if not any(target == p or target.startswith(p + ".") for p in first_party):
                        found.append(f"{where} ({prefix} may import {', '.join(first_party)})")
                elif head in STDLIB:
                    if head in no_stdlib:
                        found.append(f"{where} ({prefix} is pure: no {head})")
                elif head not in third_party:
                    found.append(f"{where} ({prefix} may not depend on {head})")
    return found


def test_every_module_follows_the_dependency_table():
    assert violations() == []


def test_the_check_finds_a_broken_rule(tmp_path):
    """Each kind of breach, planted in a copy of the layout, is reported (so the test above can fail)."""
    for pkg in ("autopilot/core", "autopilot/wire", "autopilot/shell", "sim_bridge", "gcs_scripts"):
        (tmp_path / pkg).mkdir(parents=True, exist_ok=True)
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "autopilot/__init__.py").write_text("")
    (tmp_path / "autopilot/core/bad.py").write_text("from ..shell import links\nimport pymavlink\n")
    (tmp_path / "autopilot/wire/bad.py").write_text("import socket\n")
    (tmp_path / "autopilot/shell/bad.py").write_text("from .vehicle import Vehicle\n")
    (tmp_path / "autopilot/shell/cli.py").write_text("from .vehicle import Vehicle\n")
    (tmp_path / "sim_bridge/bad.py").write_text("from autopilot.shell.simlink import SimLink\n")
    (tmp_path / "gcs_scripts/bad.py").write_text("import autopilot.wire.instance\nfrom sim_bridge import sim\n")
    found = "\n".join(violations(tmp_path))
    for expected in (
        "autopilot.core.bad imports autopilot.shell",
        "autopilot.core.bad imports pymavlink",
        "autopilot.wire.bad imports socket",
        "autopilot.shell.bad imports autopilot.shell.vehicle",
        "sim_bridge.bad imports autopilot.shell.simlink",
        "gcs_scripts.bad imports autopilot.wire.instance",
        "gcs_scripts.bad imports sim_bridge",
    ):
        assert expected in found
    assert "autopilot.shell.cli imports" not in found


def page_tables(page: Path = ARCHITECTURE_PAGE) -> list[list[list[set[str]]]]:
    """Every markdown table of the page: rows of cells, each cell the set of names it writes in backticks."""
    tables, rows = [], []
    for line in page.read_text(encoding="utf-8").splitlines() + [""]:
        if re.fullmatch(r"\|[|\-: ]+", line):
            continue  # the separator under the header
        if line.startswith("|"):
            rows.append([set(re.findall(r"`([^`]+)`", cell)) for cell in line.strip().strip("|").split("|")])
        elif rows:
            tables.append(rows[1:])  # the header row names no package
            rows = []
    return tables


def page_rules(page: Path = ARCHITECTURE_PAGE) -> tuple[dict[str, tuple[set[str], set[str]]], set[tuple[str, str]]]:
    """(package -> (may import, never imports), exceptions) as the architecture page writes them."""
    rules_table, exceptions_table = [t for t in page_tables(page) if t and len(t[0]) in (3, 4)][:2]
    rules = {next(iter(row[0])): (row[2], row[3]) for row in rules_table}
    exceptions = {(next(iter(row[0])), next(iter(row[1]))) for row in exceptions_table}
    return rules, exceptions


def test_the_architecture_page_states_these_rules():
    rules, exceptions = page_rules()
    assert set(rules) == set(RULES), "docs/architecture.md and RULES list different packages"
    for package, (first_party, third_party, no_stdlib) in RULES.items():
        may, never = rules[package]
        assert may == set(first_party) | third_party, f"{package}: the page's 'may import' differs from RULES"
        assert never == no_stdlib, f"{package}: the page's 'never imports' differs from RULES"
    assert exceptions == EXCEPTIONS | {(m, COMPOSITION_ROOT) for m in MAY_IMPORT_ROOT}


def test_the_page_check_sees_a_changed_table(tmp_path):
    """A package dropped from a row of a copy of the page is seen (so the test above can fail)."""
    text = ARCHITECTURE_PAGE.read_text(encoding="utf-8")
    changed = tmp_path / "architecture.md"
    changed.write_text(text.replace("`pymavlink`, `fastcrc` |", "`pymavlink` |", 1), encoding="utf-8")
    assert page_rules(changed)[0]["autopilot.wire"][0] != page_rules()[0]["autopilot.wire"][0]
