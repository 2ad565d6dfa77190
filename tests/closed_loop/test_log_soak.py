"""Must-show 4 of issue 21: a soak of several vehicle-hours with LOG_MAX_MB small. Flight after flight (arm, climb,
hold, land, auto-disarm) with the onboard log as the vehicle drives it; the .bin folder stays under its cap all the
time, and the newest logs are whole: pymavlink's DFReader reads every one left from its first record to its last."""

from __future__ import annotations

import pytest
from pymavlink.DFReader import DFReader_binary

from autopilot.core.params import ParamSet
from autopilot.shell.onboard_log import MB
from tests.unit.test_onboard_log import Flight

pytestmark = pytest.mark.closed_loop

SOAK_VEHICLE_S = 3 * 3600.0


def test_hours_of_flights_stay_under_log_max_mb(tmp_path) -> None:
    # At the slowest control rate (50 Hz): the log's rows are at 10 Hz of vehicle time whatever the rate, so the disk
    # sees the same hours of logging for half the ticks.
    flight = Flight(tmp_path, ParamSet({"LOG_MAX_MB": 1.0}), rate_hz=50.0)
    core = flight.loop.core
    flight.run_for(3.0)
    flights = 0
    while flight.loop.time_s < SOAK_VEHICLE_S:
        assert core.arm().ok, core.prearm_failures()
        assert core.takeoff(5.0).ok
        flight.run_for(150.0)
        assert core.land().ok
        while core.armed:
            flight.run_for(1.0)
        flight.run_for(1.0)
        flights += 1
        numbers = flight.folder.numbers()
        assert sum(flight.folder.size(n) for n in numbers) <= 1.0 * MB
    numbers = flight.folder.numbers()
    assert numbers[-1] == flights and len(numbers) >= 2  # the newest kept, the oldest gone
    for n in numbers:
        reader = DFReader_binary(str(flight.folder.file(n)))
        kinds = set()
        while (m := reader.recv_msg()) is not None:
            kinds.add(m.get_type())
        assert {"PARM", "CTUN", "EV", "MODE"} <= kinds
        assert reader.offset == flight.folder.size(n)  # read to its last byte: no torn record
