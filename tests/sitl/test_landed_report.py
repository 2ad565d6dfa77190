"""The landed state reaches the ground stations promptly after a touchdown (issue 12): the first
EXTENDED_SYS_STATE ON_GROUND the autopilot sent (its .tlog) within 1.2 s of the truth's touchdown (the sim's truth
CSV), both on vehicle time; and the client heard it.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from gcs_scripts.logread import read_tlog

pytestmark = pytest.mark.sitl

REPORT_WITHIN_S = 1.2
ON_GROUND = 1  # MAV_LANDED_STATE_ON_GROUND


def touchdown_s(truth_csv) -> float:
    """Sim time of the last touchdown: the first ground contact after the vehicle was last above 1 m."""
    with open(truth_csv) as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time_s"]) for r in rows])
    alt = np.array([float(r["alt_m"]) for r in rows])
    last_up = np.nonzero(alt > 1.0)[0][-1]
    down = np.nonzero(alt[last_up:] <= 0.0)[0]
    assert down.size, "the truth never touched down"
    return float(t[last_up + down[0]])


@pytest.mark.parametrize("seed", [1, 2])
def test_on_ground_reported_within_1_2_s_of_touchdown(sitl_factory, seed):
    v = sitl_factory(seed=seed)
    c = v.client
    c.wait_ready(vehicle_s=10.0)
    c.arm()
    c.takeoff(5.0)
    c.wait_altitude(5.0, 0.3, 2.0, vehicle_s=40.0)
    c.land()
    landed = c.wait_landed(vehicle_s=60.0)
    assert landed.landed == "ON_GROUND" and not landed.armed
    v.proc.stop()  # the autopilot closes its tlog
    touchdown = touchdown_s(v.truth_csv)
    [tlog] = v.tlogs()
    reports = read_tlog(tlog).series["landed"]
    after = reports["t"][(reports["t"] > touchdown - 5.0) & (reports["state"] == ON_GROUND)]
    assert after.size, "no EXTENDED_SYS_STATE ON_GROUND after the touchdown"
    delay = float(after[0]) - touchdown
    print(f"\nseed {seed}: ON_GROUND reported {delay:.2f} s after the truth's touchdown")
    assert 0.0 < delay <= REPORT_WITHIN_S
