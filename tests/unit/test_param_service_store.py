"""Parameter persistence: ``ParamStore`` and ``load_into``, and sets through ``ParamService`` reaching the file
(the rig: ``param_rig``). Corrupt and partly invalid files, the background writer, write failures, and SIGKILL
never leaving a torn file.
"""

import json
import multiprocessing
import pathlib
import random
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.core.params import ParamSet, as_real32
from autopilot.shell.param_service import ParamStore, load_into

from .param_rig import Link, default_wire

pytestmark = pytest.mark.unit


# --------------------------------------------------------------------------------------------- persistence


def test_set_persists_and_load_into_restores(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(path)
    link = Link({"store": store})
    link.gcs.set(b"ALT_KP", 0.7)
    link.gcs.set(b"TKOFF_ALT", 25.0)
    link.gcs.set(b"ALT_KI", 9.0)  # refused: must not reach the file
    assert store.close(timeout_s=2.0)
    stored = json.loads(path.read_text())["values"]
    assert stored == {"ALT_KP": as_real32(0.7), "TKOFF_ALT": 25.0}  # only non-defaults are kept

    restored = ParamSet()
    assert load_into(restored, ParamStore(path)) == []
    fresh = Link(params=restored)
    assert fresh.gcs.read_value("ALT_KP") == as_real32(0.7)
    assert fresh.gcs.read_value("TKOFF_ALT") == 25.0
    assert fresh.gcs.read_value("ALT_KI") == default_wire("ALT_KI")


def test_missing_file_is_not_a_warning(tmp_path):
    assert ParamStore(tmp_path / "none.json").load() == ({}, None)


@pytest.mark.parametrize("content", [b"{not json", b"", b"\xff\xfe\x00garbage", b"[1, 2]", b'{"values": 3}'])
def test_corrupt_file_is_set_aside_with_a_warning(tmp_path, content):
    path = tmp_path / "params.json"
    path.write_bytes(content)
    params = ParamSet()
    warnings = load_into(params, ParamStore(path))
    assert len(warnings) == 1 and "params.json.corrupt-1" in warnings[0] and "\n" not in warnings[0]
    assert not path.exists()
    assert (tmp_path / "params.json.corrupt-1").read_bytes() == content  # kept for a post-mortem
    assert params.as_dict() == ParamSet().as_dict()
    path.write_bytes(content)
    values, warning = ParamStore(path).load()
    assert values == {} and "corrupt-2" in warning
    assert (tmp_path / "params.json.corrupt-1").read_bytes() == content


def test_invalid_entries_are_dropped_and_the_rest_kept(tmp_path):
    path = tmp_path / "params.json"
    good = ParamStore(path)
    good.save({"ALT_KP": 0.6})
    doc = json.loads(path.read_text())
    doc["values"].update({"NOPE": 1.0, "ALT_KI": 99.0, "ALT_KD": "2", "VEH_KU": True, "LAND_SPEED": 90.0})
    path.write_text(json.dumps(doc))
    values, warning = ParamStore(path).load()
    assert values == {"ALT_KP": as_real32(0.6), "LAND_SPEED": 90.0}
    for name in ("NOPE", "ALT_KI", "ALT_KD", "VEH_KU"):
        assert name in warning
    assert path.exists()  # a partly valid file is not set aside


def test_writer_coalesces_a_burst_and_never_blocks(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(path)
    gate = threading.Event()
    writes = []
    real_save = store.save

    def slow_save(values):
        gate.wait(5.0)
        writes.append(values)
        real_save(values)

    store.save = slow_save
    for i in range(200):
        store.save_async({"TKOFF_ALT": float(i + 1)})  # returns although the writer is stuck: never blocks
    assert not store.flush(timeout_s=0.01)  # the writer is stuck on the first snapshot
    gate.set()
    assert store.flush(timeout_s=2.0)
    assert json.loads(path.read_text())["values"] == {"TKOFF_ALT": 200.0}
    assert len(writes) <= 3 and writes[-1] == {"TKOFF_ALT": 200.0}
    assert store.close()


def test_writer_puts_a_change_on_disk_promptly(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(path)
    store.start_writer()
    t0 = time.monotonic()
    store.save_async({"ALT_MAX": 50.0})
    on_disk = False
    while not on_disk and time.monotonic() - t0 < 10.0:  # a timeout, not a speed requirement
        on_disk = path.exists() and json.loads(path.read_text())["values"] == {"ALT_MAX": 50.0}
    assert on_disk  # without flush(): the writer thread puts it on disk by itself
    store.close()


def test_write_failure_is_reported_as_statustext(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    store = ParamStore(blocker / "params.json")  # its folder cannot be created
    link = Link({"store": store})
    link.gcs.set(b"ALT_KP", 0.7)
    assert link.gcs.broadcasts[-1].param_value == as_real32(0.7)  # the set itself still applies
    assert store.flush(timeout_s=2.0) is False
    link.service.poll()
    assert [sev for sev, _ in link.texts] == [mavlink2.MAV_SEVERITY_ERROR]
    link.service.poll()
    assert len(link.texts) == 1  # reported once
    store.close()


def _save_forever(path: pathlib.Path, base: int, out) -> None:
    """The child's loop: save generation after generation, reporting each one that returned."""
    store = ParamStore(path)
    gen = base
    while True:
        gen += 1
        other = float(1 + gen % 999)
        store.save({"KF_GATE": float(gen), "VEH_KU": other, "TKOFF_ALT": other, "ALT_MAX": other, "RTL_ALT": other})
        out.send(gen)


def test_sigkill_at_random_moments_never_leaves_a_torn_file(tmp_path):
    path = tmp_path / "params.json"
    rng = random.Random(20240611)
    # Forked children: a process of its own for each kill, without the interpreter start and imports of a new one.
    fork = multiprocessing.get_context("fork")
    for run in range(20):
        base = run * 40_000
        ours, theirs = fork.Pipe(duplex=False)
        child = fork.Process(target=_save_forever, args=(path, base, theirs), daemon=True)
        child.start()
        theirs.close()
        try:
            last_done = 0
            for _ in range(rng.randint(1, 25)):
                assert ours.poll(10.0), "the child saved nothing within 10 s"  # a timeout, not a speed requirement
                last_done = ours.recv()
        finally:
            child.kill()  # SIGKILL, mid-save most of the time
            child.join(5.0)
            ours.close()
        values, warning = ParamStore(path).load()
        assert warning is None, warning
        assert set(values) == {"KF_GATE", "VEH_KU", "TKOFF_ALT", "ALT_MAX", "RTL_ALT"}
        gen = int(values["KF_GATE"])
        assert last_done <= gen < base + 40_000  # a save that returned is on disk; nothing from older runs
        other = float(1 + gen % 999)
        assert values == {
            "KF_GATE": float(gen),
            "VEH_KU": other,
            "TKOFF_ALT": other,
            "ALT_MAX": other,
            "RTL_ALT": other,
        }
        assert list(tmp_path.glob(".params.json.*.tmp")) == []  # load removed a killed writer's temp file
