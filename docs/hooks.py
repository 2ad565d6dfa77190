"""MkDocs hooks (``hooks:`` in mkdocs.yml): the reference pages generated from the code, and the check that a page
names only modules, options and parameters that exist.

- ``<!-- generated: parameters -->`` in a page becomes the parameter table of ``autopilot.core.params``
  (``markdown_table()``, from the ``ParamSpec`` table); ``<!-- generated: cli -->`` the options of every console
  entry point, read from its argparse parser. Both are built at each ``mkdocs build``, never committed.
- Every page's source is scanned before it is rendered: dotted module names (``autopilot.core.x``), repository
  paths (``sim_bridge/sweep/...``), ``--options`` (against the parser of the command the span or line starts with,
  else against every parser), and UPPER_CASE names in backticks (parameters of the table, MAVLink's own names, or
  the short allow-list of other firmware's parameters below). A problem fails the build (``PluginError``, so
  ``mkdocs build --strict`` and ``make test`` stop); ``tests/unit/test_docs.py`` runs the same check on every page
  and on the README without MkDocs.

The repository root goes first on ``sys.path``, so the pages describe this checkout, not an installed copy.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import importlib.util
import re
import shlex
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# Console entry point -> (module, function). "build_parser" is called; "main" is called with no arguments and
# the parser it builds is caught at parse_args, before it runs anything (vtol-paper has no build_parser).
COMMANDS: dict[str, tuple[str, str]] = {
    "vtol-sim": ("sim_bridge.sim.cli", "build_parser"),
    "vtol-autopilot": ("autopilot.shell.cli", "build_parser"),
    "vtol-sitl": ("sim_bridge.sitl.launcher", "build_parser"),
    "vtol-gcs": ("gcs_scripts.cli", "build_parser"),
    "vtol-paper": ("sim_bridge.batch.paper", "main"),
    "vtol-bench": ("sim_bridge.tools.bench.cli", "build_parser"),
    "vtol-sweep": ("sim_bridge.sweep.cli", "build_parser"),
}
# `python -m MODULE` spellings of the commands above, and the tools that are only run that way.
PYTHON_M: dict[str, str] = {
    "autopilot": "vtol-autopilot",
    "sim_bridge.sim": "vtol-sim",
    "sim_bridge.sitl": "vtol-sitl",
    "gcs_scripts": "vtol-gcs",
    "sim_bridge.tools.bench": "vtol-bench",
    "sim_bridge.sweep": "vtol-sweep",
}
TOOLS: dict[str, tuple[str, str]] = {
    "python -m sim_bridge.tools.fault_proxy": ("sim_bridge.tools.fault_proxy.cli", "main"),
    "python -m sim_bridge.tools.same_flight": ("sim_bridge.tools.same_flight", "main"),
    "python -m sim_bridge.sweep.ranges_study": ("sim_bridge.sweep.ranges_study", "main"),
    "python -m sim_bridge.batch.consistency": ("sim_bridge.batch.consistency", "main"),
}
# Other programs' options the pages cite: the line or span starts with the program, or names it in prose.
FOREIGN_PROGRAMS = {"mavproxy.py", "dask", "pip", "pytest", "make", "python", "git", "mkdocs"}
FOREIGN_OPTIONS = {
    "--master",  # MAVProxy
    "--state-basedir",  # MAVProxy
    "--nthreads",  # dask worker
    "--no-deps",  # pip
    "--strict-markers",  # pytest
    "--dist",  # pytest-xdist
    "--no-loadscope-reorder",  # pytest-xdist
    "--reverse-within-modules",  # pytest: the suite's own audit (tests/conftest.py)
    "--strict",  # mkdocs build
    "--markdown",  # python -m autopilot.core.params
}
# Other firmware's parameters the pages cite by name (ArduPilot's and PX4's, not ours).
FOREIGN_PARAMS = {
    "PILOT_TKOFF_ALT",  # ArduCopter: the pilot's takeoff altitude (we have no throttle stick)
    "RNGFND1_GNDCLEAR",  # ArduPilot: rangefinder ground clearance (ours is ALT_RNG_GNDCLR)
    "RTL_DESCEND_ALT",  # PX4: RTL's loiter altitude (no counterpart here)
}
MARKERS = ("parameters", "cli", "identities")
MARKER = re.compile(r"<!-- generated: (\w+) -->")
FENCE = re.compile(r"^```.*?$(.*?)^```", re.M | re.S)
SPAN = re.compile(r"`([^`\n]+)`")
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")
UPPER = re.compile(r"[A-Z][A-Z0-9]*(?:_[A-Z0-9]+)+")
DOTTED = re.compile(r"(?<![\w./])(?:autopilot|sim_bridge|gcs_scripts)(?:\.[A-Za-z_]\w*)+")
PATH = re.compile(r"(?<![\w./-])(?:autopilot|sim_bridge|gcs_scripts|tests|examples|docs)/[\w./*-]*")


class _Captured(BaseException):  # not an Exception: a main that catches those must not swallow it
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        super().__init__(parser.prog)
        self.parser = parser


def _catch_parser(main) -> argparse.ArgumentParser:
    def grab(self, *_args, **_kwargs):
        raise _Captured(self)

    saved = argparse.ArgumentParser.parse_args, argparse.ArgumentParser.parse_known_args
    argparse.ArgumentParser.parse_args = argparse.ArgumentParser.parse_known_args = grab  # type: ignore[method-assign]
    try:
        main([])
    except _Captured as caught:
        return caught.parser
    finally:
        argparse.ArgumentParser.parse_args, argparse.ArgumentParser.parse_known_args = saved  # type: ignore[method-assign]
    raise RuntimeError(f"{main.__module__}.main parsed no arguments")


@functools.cache
def parser(command: str) -> argparse.ArgumentParser:
    """The argparse parser of a console entry point (``vtol-gcs``) or a ``python -m`` tool."""
    module, function = COMMANDS.get(command) or TOOLS[command]
    fn = getattr(importlib.import_module(module), function)
    return fn() if function == "build_parser" else _catch_parser(fn)


def subcommands(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def option_strings(p: argparse.ArgumentParser, hidden: bool = True) -> set[str]:
    """Its options; ``hidden=False`` leaves out those its help hides (``argparse.SUPPRESS``)."""
    return {s for a in p._actions if hidden or a.help != argparse.SUPPRESS for s in a.option_strings}


@functools.cache
def all_options(hidden: bool = True) -> frozenset[str]:
    """Every option of every command and subcommand."""

    def walk(p: argparse.ArgumentParser) -> Iterator[str]:
        yield from option_strings(p, hidden)
        for sub in subcommands(p).values():
            yield from walk(sub)

    return frozenset(o for c in (*COMMANDS, *TOOLS) for o in walk(parser(c)))


# ---- generated pages ----------------------------------------------------------------------------------------


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _options_table(p: argparse.ArgumentParser) -> list[str]:
    rows = ["| option | default | what |", "|---|---|---|"]
    fmt = argparse.HelpFormatter(p.prog)
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction) or a.help == argparse.SUPPRESS:
            continue
        name = ", ".join(a.option_strings) or a.metavar or a.dest
        if a.option_strings and a.nargs != 0:
            name += f" {a.metavar or a.dest.upper()}"
        shown = a.nargs != 0 and a.default is not None and a.default is not argparse.SUPPRESS
        default = f"`{a.default}`" if shown else ""
        helptext = fmt._expand_help(a) if a.help else ""
        if a.choices and not isinstance(a.choices, dict):
            helptext += f" (one of {', '.join(map(str, a.choices))})"
        rows.append(f"| `{_cell(name)}` | {_cell(default)} | {_cell(helptext)} |")
    return rows


def _command_section(p: argparse.ArgumentParser, title: str, depth: int) -> list[str]:
    lines = [f"{'#' * depth} `{title}`", ""]
    if p.description:
        lines += [_cell(p.description), ""]
    lines += ["```text", p.format_usage().strip(), "```", ""]
    lines += _options_table(p) + [""]
    if p.epilog:
        lines += [_cell(p.epilog), ""]
    for name, sub in subcommands(p).items():
        lines += _command_section(sub, f"{title} {name}", min(depth + 1, 4))
    return lines


def cli_reference() -> str:
    lines: list[str] = []
    for command in (*COMMANDS, *TOOLS):
        lines += _command_section(parser(command), command, 2)
    return "\n".join(lines)


def parameter_reference() -> str:
    from autopilot.core import params_px4
    from autopilot.core.params import markdown_table

    px4 = (
        "### The same parameters under PX4's names\n\nWith `--identity px4` the parameter protocol serves these "
        "PX4 names, types and units in place of the parameter each maps to (the rest keep their names; integer ones "
        "are INT32 there, byte-wise). A value set under one identity is the same setting under the other.\n\n"
    )
    return markdown_table() + "\n\n" + px4 + params_px4.markdown_table()


def expand(markdown: str) -> str:
    """The page with each ``<!-- generated: NAME -->`` marker replaced by what the code says today."""

    def one(match: re.Match) -> str:
        name = match.group(1)
        if name not in MARKERS:
            raise ValueError(f"unknown generated block {name!r} (known: {', '.join(MARKERS)})")
        if name == "identities":
            from autopilot.shell.counterparts import markdown as identities

            return identities()
        return parameter_reference() if name == "parameters" else cli_reference()

    return MARKER.sub(one, markdown)


# ---- the check ----------------------------------------------------------------------------------------------


@functools.cache
def mavlink_names() -> frozenset[str]:
    """MAVLink's message, enum and enum-entry names, and every tail of them (``ON_GROUND`` of
    ``MAV_LANDED_STATE_ON_GROUND``), so the pages may cite them as ground stations show them."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    names = {m.msgname for m in mav.mavlink_map.values()} | set(mav.enums)
    names |= {e.name for entries in mav.enums.values() for e in entries.values()}
    tails = {"_".join(n.split("_")[i:]) for n in names for i in range(len(n.split("_")))}
    return frozenset(t for t in tails if "_" in t) | frozenset(names)


@functools.cache
def parameter_names() -> frozenset[str]:
    from autopilot.core.params import PARAMS
    from autopilot.core.params_px4 import PX4_PARAMS

    return frozenset(s.name for s in PARAMS) | frozenset(p.name for p in PX4_PARAMS)


def _module_problem(dotted: str) -> str | None:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            spec = importlib.util.find_spec(".".join(parts[:i]))
        except (ImportError, ValueError, AttributeError):
            spec = None
        if spec is None:
            continue
        obj: object = importlib.import_module(".".join(parts[:i]))
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return f"module or name `{dotted}` does not exist (no `{attr}` in `{'.'.join(parts[:i])}`)"
            obj = getattr(obj, attr)
        return None
    return f"module `{dotted}` does not exist"


def _path_problem(path: str) -> str | None:
    path = path.rstrip(".,;:)")
    if any(ch in path for ch in "*?["):
        return None if any(ROOT.glob(path)) else f"no file matches `{path}`"
    return None if (ROOT / path).exists() else f"path `{path}` does not exist"


def _tokens(text: str) -> list[str]:
    try:
        return shlex.split(text, comments=True)
    except ValueError:
        return text.split()


def _command_at(tokens: list[str]) -> tuple[str | None, int, bool]:
    """(our command, index after it, foreign) for a span or code line: ``vtol-gcs param set`` or ``python -m X``."""
    for i, tok in enumerate(tokens):
        name = tok.rsplit("/", 1)[-1]
        if name in COMMANDS:
            return name, i + 1, False
        if name in ("python", "python3") and tokens[i + 1 : i + 2] == ["-m"] and i + 2 < len(tokens):
            module = tokens[i + 2]
            if module in PYTHON_M:
                return PYTHON_M[module], i + 3, False
            if f"python -m {module}" in TOOLS:
                return f"python -m {module}", i + 3, False
            return None, i + 3, True
        if name in FOREIGN_PROGRAMS:
            return None, i + 1, True
    return None, 0, False


def _option_problems(text: str) -> list[str]:
    tokens = _tokens(text)
    command, start, foreign = _command_at(tokens)
    if foreign:
        return []
    known = set(all_options()) | FOREIGN_OPTIONS
    first_known = known
    if command:
        p = parser(command)
        first_known = option_strings(p)
        for tok in tokens[start:]:
            if tok.startswith("-"):
                break
            if tok in subcommands(p):  # `vtol-gcs mission upload`: the options of the last subcommand named
                p = subcommands(p)[tok]
                command = f"{command} {tok}"
                first_known = first_known | option_strings(p)
    out = []
    for tok in tokens[start:] if command else tokens:
        for j, opt in enumerate(OPTION.findall(tok)):
            allowed = first_known if j == 0 and tok.startswith("--") else known
            if opt not in allowed:
                where = f"`{command}`" if command and allowed is first_known else "any command"
                out.append(f"option `{opt}` is not an option of {where} (in `{text.strip()}`)")
    return out


def _param_problems(span: str) -> list[str]:
    names = [span] if UPPER.fullmatch(span) else []
    names += re.findall(r"param\.([A-Z][A-Z0-9_]*)", span)
    toks = span.split()
    names += [toks[i + 1] for i, t in enumerate(toks[:-1]) if t in ("set", "get") and "param" in toks[:i]]
    ok = parameter_names() | mavlink_names() | FOREIGN_PARAMS
    return [
        f"`{n}` is not a parameter of the table, a MAVLink name or an allowed foreign parameter"
        for n in names
        if UPPER.fullmatch(n) and n not in ok
    ]


def problems(markdown: str) -> list[str]:
    """What a page names that does not exist: modules, paths, options, parameters."""
    code_lines = [line for block in FENCE.findall(markdown) for line in block.splitlines() if line.strip()]
    prose = FENCE.sub("", markdown)
    spans = SPAN.findall(prose)
    out: list[str] = []
    for dotted in sorted(set(DOTTED.findall(markdown))):
        if problem := _module_problem(dotted):
            out.append(problem)
    for path in sorted(set(PATH.findall(markdown))):
        if problem := _path_problem(path):
            out.append(problem)
    for text in spans + code_lines:
        out += _option_problems(text)
        out += _param_problems(text.strip())
    return out


# ---- MkDocs events ------------------------------------------------------------------------------------------


def on_page_markdown(markdown: str, page, config, files) -> str:
    from mkdocs.exceptions import PluginError

    found = problems(markdown)
    if found:
        raise PluginError(f"{page.file.src_uri}: " + "; ".join(found))
    return expand(markdown)


FIGURES = ROOT / "sim_bridge" / "sweep" / "studies" / "figures"


def on_files(files, config):
    """The sweep studies' figures, kept beside the studies that draw them, served under ``figures/``."""
    from mkdocs.structure.files import File

    for png in sorted(FIGURES.glob("*.png")):
        files.append(File.generated(config, f"figures/{png.name}", abs_src_path=str(png)))
    return files
