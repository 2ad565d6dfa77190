"""What every mission client test checks, from the autopilot's own tlog (its timestamps are vehicle time):
each MISSION_ITEM_REACHED within WP_ALT_ACC of its item's altitude on the estimate, each hold the item asked for
honoured within one tick (REACHED(k) to MISSION_CURRENT moving past k), and the flight ending landed and
disarmed. The report is :mod:`gcs_scripts.mission_report`'s, the one ``vtol-gcs analyze`` prints.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from gcs_scripts.client import VehicleClient
from gcs_scripts.logread import LogError, read_tlog
from gcs_scripts.mission_report import mission_report

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "missions"
TICK_S = 0.01  # the test vehicles' default rate, 100 Hz
TLOG_WALL_S = 15.0  # the autopilot flushes its tlog once a wall second


def flight_rows(vehicle, watcher: VehicleClient, since_s: float) -> list[dict]:
    """The reached events after vehicle time ``since_s``, once the tlog holds the end of the flight (a disarmed
    HEARTBEAT after the last of them). Re-read while the watcher keeps reading the link; bounded in wall time."""
    end = time.monotonic() + TLOG_WALL_S
    rows: list[dict] = []
    while time.monotonic() < end:
        try:
            log = read_tlog(vehicle.tlogs()[-1])
        except (LogError, IndexError):
            log = None
        if log is not None:
            rep = mission_report(log)
            rows = [r for r in (rep or {"reached": []})["reached"] if r["reached_at_s"] >= since_s]
            hb = log["hb"]
            after = hb["t"] > (rows[-1]["reached_at_s"] if rows else since_s)
            if rows and after.any() and hb["armed"][after][-1] == 0.0:
                return rows
        watcher.pump(0.5)
    pytest.fail(f"the tlog did not show the flight's end within {TLOG_WALL_S:g} s; reached so far: {rows}", False)


def check_flight(
    rows: list[dict], expect_seqs: list[int], acc_m: float, optional: tuple[int, ...] = (), tick_s: float = TICK_S
) -> str:
    """Assert the rules of the module docstring (the items reached: ``expect_seqs`` in order, and any of
    ``optional``, e.g. a LAND the vehicle may report at touchdown); a one-line summary for the test's output."""
    seqs = [r["seq"] for r in rows]
    assert [s for s in seqs if s not in optional] == expect_seqs, f"items reached {seqs}, expected {expect_seqs}"
    worst_err, worst_hold = 0.0, 0.0
    for r in rows:
        assert r["target_from"] != "reference", f"item {r['seq']}: its MISSION_ITEM_INT is not in the tlog"
        if r["target_from"] == "none":
            continue  # an item without an altitude (DO_JUMP): reached when executed
        err = r["est_err_m"]
        assert r["est_interp_m"] == 0.0, f"item {r['seq']}: no estimate in the tick it was reached"
        assert abs(err) <= acc_m + 1e-6, f"item {r['seq']} reached at {r['est_alt_m']:.3f} m, {err:+.3f} m off"
        worst_err = max(worst_err, abs(err))
        if r["hold_asked_s"]:
            assert r["hold_s"] is not None, f"item {r['seq']}: the mission never moved past it"
            off = r["hold_s"] - r["hold_asked_s"]
            assert abs(off) <= tick_s + 1e-6, f"item {r['seq']} held {r['hold_s']:.3f} s for {r['hold_asked_s']} s"
            worst_hold = max(worst_hold, abs(off))
    return (
        f"{len(rows)} items reached, worst |error| {worst_err:.3f} m (≤ {acc_m:g}), worst hold error {worst_hold:.3f} s"
    )


def landed_and_disarmed(watcher: VehicleClient, vehicle_s: float = 90.0) -> None:
    st = watcher.wait_landed(vehicle_s=vehicle_s)
    assert st.landed == "ON_GROUND" and not st.armed
