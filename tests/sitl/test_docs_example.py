"""The pytest-plugin example of the docs (docs/pytest-plugin.md), run as a user would: copied into a fresh folder
outside the repository and run by ``python -m pytest`` there, against the installed package (its ``pytest11``
entry point)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.sitl

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "pytest-plugin.md"


def docs_example() -> str:
    """The page's first ```python block: the complete test file it shows."""
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
    assert blocks, f"{PAGE.name} has no ```python example"
    return blocks[0]


def test_docs_example_is_short_and_uses_the_fixture():
    code = docs_example()
    body = [line for line in code.splitlines() if line.strip()]
    assert len(body) <= 5 and body[0].startswith("def test_") and "(sitl)" in body[0]


def test_docs_example_passes_in_a_fresh_folder(tmp_path):
    repo = ROOT
    work = tmp_path / "user-project"
    work.mkdir()
    assert repo not in work.parents
    (work / "test_example.py").write_text(docs_example())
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
