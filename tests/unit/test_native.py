"""The flight core's compiled modules (autopilot.native, setup.py): a stale build is never run (the flights:
tests/closed_loop/test_native_flights.py)."""

from __future__ import annotations

import importlib
import importlib.machinery
import json
import sys
import types
from pathlib import Path

import pytest

from autopilot import native

SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]


def _built(folder: Path, source: str, recorded: str | None) -> None:
    """A module ``m`` in ``folder`` with ``source``, a file where its compiled build would be (not loadable: were
    it imported, the import would fail), and the build's record of the source's hash (``recorded``)."""
    (folder / "m.py").write_text(source)
    (folder / f"m{SUFFIX}").write_bytes(b"not an extension module")
    if recorded is not None:
        (folder / native.STAMP).write_text(json.dumps({"m": recorded}))


@pytest.mark.unit
def test_a_source_changed_since_its_build_is_stale(tmp_path):
    _built(tmp_path, "X = 1\n", native.source_hash_of(b"X = 1\n"))
    assert native.stale(tmp_path, ("m",)) == []
    (tmp_path / "m.py").write_text("X = 2\n")
    assert native.stale(tmp_path, ("m",)) == ["m"]
    (tmp_path / native.STAMP).unlink()
    assert native.stale(tmp_path, ("m",)) == ["m"]  # no record of the build: not to be trusted
    (tmp_path / f"m{SUFFIX}").unlink()
    assert native.stale(tmp_path, ("m",)) == []  # nothing compiled: nothing stale


def _probe(tmp_path: Path, monkeypatch) -> str:
    """A package ``vtol_native_probe`` whose modules are in ``tmp_path``; the import system as it was after the test."""
    package = "vtol_native_probe"
    parent = types.ModuleType(package)
    parent.__path__ = [str(tmp_path)]
    monkeypatch.setitem(sys.modules, package, parent)
    monkeypatch.delitem(sys.modules, f"{package}.m", raising=False)
    monkeypatch.setattr(sys, "meta_path", list(sys.meta_path))
    return package


@pytest.mark.unit
def test_a_stale_build_runs_from_its_source(tmp_path, capsys, monkeypatch):
    package = _probe(tmp_path, monkeypatch)
    _built(tmp_path, "X = 2\n", native.source_hash_of(b"X = 1\n"))
    assert native.use_sources_if_stale(package, tmp_path, ("m",)) == []
    m = importlib.import_module(f"{package}.m")
    assert m.X == 2 and m.__file__ == str(tmp_path / "m.py")
    assert "m.py changed since compiled" in capsys.readouterr().err
    sys.modules.pop(f"{package}.m")


@pytest.mark.unit
def test_a_fresh_build_is_left_to_the_import_system_unless_told(tmp_path, monkeypatch):
    package = _probe(tmp_path, monkeypatch)
    _built(tmp_path, "X = 1\n", native.source_hash_of(b"X = 1\n"))
    monkeypatch.delenv(native.PURE_ENV, raising=False)
    assert native.use_sources_if_stale(package, tmp_path, ("m",)) == ["m"]
    with pytest.raises(ImportError):  # the import system takes the (planted, unloadable) extension before the source
        importlib.import_module(f"{package}.m")
    monkeypatch.setenv(native.PURE_ENV, "1")
    assert native.use_sources_if_stale(package, tmp_path, ("m",)) == []
    assert importlib.import_module(f"{package}.m").X == 1
    sys.modules.pop(f"{package}.m")
