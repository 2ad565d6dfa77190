"""The parameter file's one layout (autopilot/wire/param_file.py): what the sweep's SITL runs write is what the
autopilot's ParamStore reads, and the store writes the same layout."""

from __future__ import annotations

import json

import pytest

from autopilot.shell.param_service import ParamStore
from autopilot.wire.param_file import PARAM_FILE_NAME, document_values, param_document


def test_a_sweep_written_file_is_read_by_the_store(tmp_path):
    values = {"ALT_KP": 0.7, "VEH_MASS": 2.9}
    (tmp_path / PARAM_FILE_NAME).write_text(json.dumps(param_document(values)), encoding="utf-8")
    loaded, warning = ParamStore(tmp_path / PARAM_FILE_NAME).load()
    assert warning is None
    assert loaded == pytest.approx(values)


def test_the_store_writes_the_documents_layout_sorted(tmp_path):
    path = tmp_path / PARAM_FILE_NAME
    ParamStore(path).save({"VEH_MASS": 2.9, "ALT_KP": 0.7})
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc == param_document({"ALT_KP": 0.7, "VEH_MASS": 2.9})
    assert list(doc["values"]) == ["ALT_KP", "VEH_MASS"]


@pytest.mark.parametrize("doc", [{}, {"values": [1, 2]}, {"values": "ALT_KP"}])
def test_a_document_without_a_values_table_has_none(doc):
    assert document_values(doc) is None
