"""The README's pytest-plugin example, run as a user would: copied into a fresh folder outside the repository
and run by ``python -m pytest`` there, against the installed package (its ``pytest11`` entry point)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.sitl

README = Path(__file__).resolve().parents[2] / "README.md"
SECTION = "## Testing your own code against vtol-sitl"


def readme_example() -> str:
    text = README.read_text()
    assert SECTION in text, f"README has no section {SECTION!r}"
    section = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "the section has no ```python example"
    return blocks[0]


def test_readme_example_is_short_and_uses_the_fixture():
    code = readme_example()
    body = [line for line in code.splitlines() if line.strip()]
    assert len(body) <= 5 and body[0].startswith("def test_") and "(sitl)" in body[0]


def test_readme_example_passes_in_a_fresh_folder(tmp_path):
    repo = README.parent
    work = tmp_path / "user-project"
    work.mkdir()
    assert repo not in work.parents
    (work / "test_example.py").write_text(readme_example())
    p = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_example.py"],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    assert "1 passed" in p.stdout
    # It really ran against the installed package, not a copy next to the test.
    assert not (work / "gcs_scripts").exists() and not (work / "sim_bridge").exists()
