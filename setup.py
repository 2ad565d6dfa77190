"""The build's one step beyond pyproject.toml: the flight core and the per-tick path compiled with mypyc
(docs/performance.md).

mypyc is the compiler that ships with mypy (it compiles mypy itself): it turns the annotated modules of
``autopilot.native.COMPILED`` (by package) into C extensions, in one group (one shared library, so compiled code
calls compiled code directly across packages), the same code and the same IEEE-754 double arithmetic, without the
interpreter's per-bytecode cost. Without a C compiler, or with ``VTOL_PURE_PYTHON`` set, nothing is compiled and
the modules run as Python; a failed compile is not a failed install (the extensions are optional).
"""

import importlib.util
import json
import os
from pathlib import Path

from setuptools import setup


def _native():
    """autopilot/native.py by its path (the package is not importable while it is being built)."""
    spec = importlib.util.spec_from_file_location("_vtol_native", "autopilot/native.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def compiled_extensions(native) -> list:
    if os.environ.get(native.PURE_ENV):
        return []
    try:
        from mypyc.build import mypycify
    except ImportError:
        return []
    folders = {p: Path(*p.split(".")) for p in native.COMPILED}
    paths = [str(folders[p] / f"{n}.py") for p, names in native.COMPILED.items() for n in names]
    # -ffp-contract=off: no fused multiply-add, so every product and sum is rounded as the interpreter rounds it.
    os.environ["CFLAGS"] = (os.environ.get("CFLAGS", "") + " -ffp-contract=off").strip()
    extensions = mypycify(paths, opt_level="3", group_name="vtol_core")
    for ext in extensions:
        ext.optional = True
    for p, names in native.COMPILED.items():
        hashes = {n: native.source_hash(folders[p] / f"{n}.py") for n in names}
        (folders[p] / native.STAMP).write_text(json.dumps(hashes, indent=1) + "\n")
    return extensions


# The record of the compiled sources goes with them (a wheel's packages, as the source tree's).
NATIVE = _native()
setup(ext_modules=compiled_extensions(NATIVE), package_data={p: [NATIVE.STAMP] for p in NATIVE.COMPILED})
