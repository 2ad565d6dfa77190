"""The docs site and the README name only what exists, and the reference pages are generated from the code.

The check itself is ``docs/hooks.py`` (the MkDocs build runs it on every page and fails on a problem); here it runs
without MkDocs on every page and on the README, and on planted mistakes, so it can be seen to fail.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from autopilot.core.params import PARAMS, markdown_table

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
PAGES = sorted(DOCS.rglob("*.md"))


def _load_hooks():
    spec = importlib.util.spec_from_file_location("vtol_docs_hooks", DOCS / "hooks.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks = _load_hooks()


@pytest.mark.parametrize("page", [*PAGES, README], ids=lambda p: str(p.relative_to(ROOT)))
def test_page_names_only_modules_options_and_parameters_that_exist(page):
    assert hooks.problems(page.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("Set `NO_SUCH_PARAM` to 1.", "`NO_SUCH_PARAM` is not a parameter"),
        ("`vtol-gcs param set NO_SUCH_PARAM 2`", "`NO_SUCH_PARAM` is not a parameter"),
        ('```toml\n"param.ALT_KPP" = { values = [1] }\n```', "`ALT_KPP` is not a parameter"),
        ("`--no-such-option`", "option `--no-such-option` is not an option of any command"),
        ("`vtol-sitl --alt 3`", "option `--alt` is not an option of `vtol-sitl`"),  # vtol-gcs takeoff's, not its
        (
            "```sh\nvtol-gcs takeoff --alt 10 --hold 3 --no-such\n```",
            "option `--no-such` is not an option of `vtol-gcs takeoff`",
        ),
        ("`vtol-gcs mission upload --alt 3 FILE`", "option `--alt` is not an option of `vtol-gcs mission upload`"),
        ("`autopilot.core.no_such_module`", "`autopilot.core.no_such_module` does not exist"),
        ("`autopilot.core.design.no_such_name`", "no `no_such_name` in `autopilot.core.design`"),
        ("see `sim_bridge/no_such_file.py`", "path `sim_bridge/no_such_file.py` does not exist"),
    ],
)
def test_the_check_finds_what_does_not_exist(text, expected):
    found = "\n".join(hooks.problems(text))
    assert expected in found


def test_the_check_passes_what_exists():
    text = (
        "`ALT_KP`, `RTL_ALT`, `SIM_STATE`, `MAV_CMD_INJECT_FAILURE`, `ON_GROUND`, `PILOT_TKOFF_ALT`; "
        "`vtol-gcs takeoff --alt 10 --tol 0.3`, `vtol-sitl --speed 0 --no-spin`, "
        "`python -m gcs_scripts takeoff --alt 5`, "
        "`vtol-sitl --autopilot-arg=--identity=generic`, `mavproxy.py --master=udpin:127.0.0.1:14550`, "
        "`autopilot.core.design.lqe`, `gcs_scripts.client.VehicleClient`, `autopilot/core/params.py`, "
        '`tests/unit/test_wire_*.py`\n```toml\n"param.VEH_MASS" = { same_as = "sim.mass" }\n```\n'
    )
    assert hooks.problems(text) == []


def test_parameter_page_is_the_paramspec_table():
    page = (DOCS / "reference" / "parameters.md").read_text(encoding="utf-8")
    assert "<!-- generated: parameters -->" in page, "the parameter page lost its generated table"
    built = hooks.expand(page)
    assert markdown_table() in built
    for spec in PARAMS:
        assert re.search(rf"^\| `{spec.name}` \| {spec.default:g} \|", built, re.M), spec.name


def test_cli_page_lists_every_option_of_every_entry_point():
    page = (DOCS / "reference" / "cli.md").read_text(encoding="utf-8")
    assert "<!-- generated: cli -->" in page
    built = hooks.expand(page)
    entry_points = set(re.findall(r'^(vtol-[a-z]+) = "', (ROOT / "pyproject.toml").read_text(), re.M))
    assert entry_points == set(hooks.COMMANDS), "pyproject.toml's console scripts and the CLI reference differ"
    for command in (*hooks.COMMANDS, *hooks.TOOLS):
        assert f"## `{command}`" in built
    for option in hooks.all_options(hidden=False):
        assert f"`{option}" in built or f", {option}" in built, option
    for sub in ("vtol-gcs takeoff", "vtol-gcs mission upload", "vtol-gcs param set"):
        assert f"`{sub}`" in built


def test_an_unknown_generated_block_is_refused():
    with pytest.raises(ValueError, match="unknown generated block"):
        hooks.expand("<!-- generated: no_such_table -->")


def test_readme_is_one_or_two_screens_with_the_two_commands_first():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) < 150
    head = "\n".join(lines[:8])
    assert "make demo" in head and "make test" in head
    assert head.index("make demo") < head.index("make test")


def test_readme_links_into_the_docs_resolve():
    links = re.findall(r"\]\((docs/[^)#]+)(?:#[^)]*)?\)", README.read_text(encoding="utf-8"))
    assert links, "the README links nowhere into the docs"
    for link in links:
        assert (ROOT / link).exists(), link


def test_every_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    for page in PAGES:
        assert str(page.relative_to(DOCS)) in nav, f"{page.name} is not in mkdocs.yml's nav"
